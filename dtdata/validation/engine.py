"""Validation of tables, recordings and datasets against ``schemas/``.

Validation collects every failure into a :class:`Report` instead of stopping
at the first. Each :class:`Failure` carries a reason code from
:data:`dtdata.validation.schema.RULES`; :data:`dtdata.validation.schema.RULE_DESCRIPTIONS` says
what each means, and ``docs/tables.md`` lists them.

Rows are 0-based positions in the table as stored. When one rule fails on
many rows of one column, the report lists the first ``max_rows`` (default
100) of them as failures and keeps a count of the rest; :meth:`Report.rows`
returns every failing row index as a compact integer array, so nothing is
lost and memory stays bounded.

Example:
    >>> report = validate_path("build/demo")  # doctest: +SKIP
    >>> report.ok  # doctest: +SKIP
    True
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from dtdata.validation.schema import (
    _ARROW_ERRORS,
    _CLASS_COUNTS,
    EXTRA_TABLES,
    MAX_ROWS,
    RULES,
    TABLES,
    TIME_TOLERANCE_S,
    WARNING_RULES,
    Column,
    _accepts,
    _check_table_name,
    _columns,
    _fmt,
    _load,
)

logger = logging.getLogger(__name__)


# --------------------------------------------------------------------------- report


@dataclass(frozen=True)
class Failure:
    """One validation failure.

    Attributes:
        table: Table name, prefixed by the recording folder in a dataset
            (``demo01/tracks``); ``recording`` when a path holds no recording.
        column: Column name, ``"trackId,frame"`` for a key, or None.
        row: 0-based row position in the table, or None for the whole column/table.
        rule: Reason code, one of :data:`RULES`.
        message: What is wrong and what was expected.

    Example:
        >>> str(Failure("tracks", "speed", 3, "minimum", "speed = -1 is below the minimum 0"))
        'tracks speed 3 minimum: speed = -1 is below the minimum 0'
    """

    table: str
    column: str | None
    row: int | None
    rule: str
    message: str

    @property
    def severity(self) -> str:
        """``"warning"`` for the rules in :data:`dtdata.validation.schema.WARNING_RULES`, else ``"error"``."""
        return "warning" if self.rule in WARNING_RULES else "error"

    def __str__(self) -> str:
        column = "-" if self.column is None else self.column
        row = "-" if self.row is None else str(self.row)
        tag = " (warning)" if self.severity == "warning" else ""
        return f"{self.table} {column} {row} {self.rule}{tag}: {self.message}"


_Key = tuple[str, str | None, str]


class Report:
    """Every failure found by a validation, with reason codes, tables, columns and rows.

    At most ``max_rows`` failures are listed per (table, column, rule); the
    rest are counted in :attr:`omitted`, and :meth:`rows` returns every
    failing row index of a group. :meth:`by_rule` counts listed and omitted.

    Example:
        >>> report = Report()
        >>> report.add(Failure("tracks", None, None, "missing-table", "tracks.parquet not found"))
        >>> report.ok, report.by_rule()
        (False, {'missing-table': 1})
    """

    def __init__(self, max_rows: int = MAX_ROWS) -> None:
        if max_rows < 0:
            raise ValueError(f"max_rows must be >= 0, got {max_rows}")
        self.max_rows = max_rows
        self._failures: list[Failure] = []
        self._listed: dict[_Key, int] = {}
        self._omitted: dict[_Key, int] = {}
        self._rows: dict[_Key, list[np.ndarray]] = {}

    @property
    def ok(self) -> bool:
        """True when nothing failed, or only warnings (:data:`dtdata.validation.schema.WARNING_RULES`)."""
        return self.errors == 0

    @property
    def errors(self) -> int:
        """Number of failures that are errors (not warnings), listed and omitted."""
        listed = sum(f.rule not in WARNING_RULES for f in self._failures)
        return listed + sum(n for (_, _, r), n in self._omitted.items() if r not in WARNING_RULES)

    @property
    def failures(self) -> list[Failure]:
        """The listed failures, in the order they were found."""
        return list(self._failures)

    @property
    def omitted(self) -> dict[_Key, int]:
        """Number of failing rows not listed, per (table, column, rule)."""
        return dict(self._omitted)

    @property
    def count(self) -> int:
        """Number of failures, listed and omitted."""
        return len(self._failures) + sum(self._omitted.values())

    def add(self, failure: Failure) -> None:
        """Add one failure (listed, or counted once the group is full)."""
        if failure.rule not in RULES:
            raise ValueError(f"unknown rule {failure.rule!r}; expected one of: {', '.join(RULES)}")
        key = (failure.table, failure.column, failure.rule)
        if failure.row is not None:
            self._rows.setdefault(key, []).append(np.array([failure.row], dtype=np.int64))
        if self._listed.get(key, 0) < self.max_rows or failure.row is None:
            self._listed[key] = self._listed.get(key, 0) + 1
            self._failures.append(failure)
        else:
            self._omitted[key] = self._omitted.get(key, 0) + 1

    def add_rows(
        self,
        table: str,
        column: str | None,
        rule: str,
        rows: np.ndarray,
        message: Callable[[int], str],
    ) -> None:
        """Add one failure per row; ``message(i)`` describes ``rows[i]``.

        Only the rows that fit under ``max_rows`` are turned into messages.
        """
        if rule not in RULES:
            raise ValueError(f"unknown rule {rule!r}; expected one of: {', '.join(RULES)}")
        rows = np.asarray(rows, dtype=np.int64)
        if rows.size == 0:
            return
        key = (table, column, rule)
        self._rows.setdefault(key, []).append(rows)
        room = max(self.max_rows - self._listed.get(key, 0), 0)
        shown = min(room, rows.size)
        for i in range(shown):
            self._failures.append(Failure(table, column, int(rows[i]), rule, message(i)))
        self._listed[key] = self._listed.get(key, 0) + shown
        if rows.size > shown:
            self._omitted[key] = self._omitted.get(key, 0) + int(rows.size - shown)

    def rows(self, table: str, column: str | None, rule: str) -> np.ndarray:
        """Every failing row index of one (table, column, rule), listed or not.

        Example:
            >>> Report().rows("tracks", "speed", "minimum").size
            0
        """
        parts = self._rows.get((table, column, rule), [])
        return np.concatenate(parts) if parts else np.empty(0, dtype=np.int64)

    def by_rule(self) -> dict[str, int]:
        """Number of failures per rule, listed and omitted, in :data:`RULES` order."""
        counts = dict.fromkeys(RULES, 0)
        for f in self._failures:
            counts[f.rule] += 1
        for (_, _, rule), n in self._omitted.items():
            counts[rule] += n
        return {rule: n for rule, n in counts.items() if n}

    def extend(self, other: Report, prefix: str = "") -> None:
        """Add the failures of another report, naming tables ``prefix/table``."""

        def name(table: str) -> str:
            return f"{prefix}/{table}" if prefix else table

        for f in other._failures:
            key = (name(f.table), f.column, f.rule)
            self._failures.append(Failure(key[0], f.column, f.row, f.rule, f.message))
            self._listed[key] = self._listed.get(key, 0) + 1
        for (t, c, r), n in other._omitted.items():
            key = (name(t), c, r)
            self._omitted[key] = self._omitted.get(key, 0) + n
        for (t, c, r), parts in other._rows.items():
            self._rows.setdefault((name(t), c, r), []).extend(parts)

    def summary(self) -> str:
        """One line: how many failures of which rules, or that all is well."""
        if not self._failures and not self._omitted:
            return "OK: no failures"
        if self.ok:
            return f"OK: no errors, {self.count} warning(s): " + ", ".join(
                f"{rule} {n}" for rule, n in self.by_rule().items()
            )
        tables = {f.table for f in self._failures} | {t for t, _, _ in self._omitted}
        rules = ", ".join(f"{rule} {n}" for rule, n in self.by_rule().items())
        return f"FAILED: {self.count} failure(s) in {len(tables)} table(s): {rules}"

    def to_text(self, limit: int | None = 50) -> str:
        """Render the report, one line per failure (``table column row rule: message``).

        Args:
            limit: Most failure lines to show (None: all listed failures).

        Example:
            >>> Report().to_text()
            'OK: no failures'
        """
        shown = self._failures if limit is None else self._failures[:limit]
        lines = [str(f) for f in shown]
        if len(shown) < len(self._failures):
            lines.append(f"... {len(self._failures) - len(shown)} more listed failure(s) not shown")
        for (table, column, rule), n in self._omitted.items():
            lines.append(f"{table} {column or '-'} - {rule}: {n} more row(s) not listed")
        lines.append(self.summary())
        return "\n".join(lines)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-serialisable view: ok, count, by_rule, failures and omitted counts.

        Example:
            >>> Report().to_dict()["ok"]
            True
        """
        return {
            "ok": self.ok,
            "count": self.count,
            "by_rule": self.by_rule(),
            "errors": self.errors,
            "failures": [asdict(f) | {"severity": f.severity} for f in self._failures],
            "omitted": [
                {"table": t, "column": c, "rule": r, "count": n}
                for (t, c, r), n in self._omitted.items()
            ],
        }

    def __repr__(self) -> str:
        return f"<Report {self.summary()}>"


# --------------------------------------------------------------------------- single table


def _is_kind(value: Any, kind: str) -> bool:
    """Whether one Python value may stand in a column of ``kind`` (None/NaN/NA: yes)."""
    if value is None or value is pd.NA or (isinstance(value, float) and np.isnan(value)):
        return True
    if isinstance(value, bool | np.bool_):
        return kind == "boolean"
    if kind == "integer":
        return isinstance(value, int | np.integer) or (
            isinstance(value, float | np.floating)
            and np.isfinite(value)
            and float(value).is_integer()
        )
    if kind == "number":
        return isinstance(value, int | float | np.integer | np.floating)
    if kind == "string":
        return isinstance(value, str)
    return False


def _series_to_arrow(
    report: Report, table: str, col: Column, series: pd.Series
) -> tuple[pa.Array | None, np.ndarray]:
    """Convert a column to Arrow; mixed object columns report their wrong values."""
    pre_bad = np.zeros(len(series), dtype=bool)
    try:
        return pa.array(series, from_pandas=True), pre_bad
    except _ARROW_ERRORS:
        pass
    values = series.to_numpy(dtype=object)
    pre_bad = ~np.fromiter((_is_kind(v, col.kind) for v in values), dtype=bool, count=len(values))
    rows = np.flatnonzero(pre_bad)
    report.add_rows(
        table,
        col.name,
        "type",
        rows,
        lambda i: f"{col.name} = {values[rows[i]]!r} is not a {col.kind} value",
    )
    cleaned = np.where(pre_bad, None, values)
    try:
        return pa.array(cleaned, from_pandas=True), pre_bad
    except _ARROW_ERRORS:
        return None, pre_bad


def _check_values(
    report: Report, table: str, col: Column, arr: pa.Array | pa.ChunkedArray, pre_bad: np.ndarray
) -> pa.Array | None:
    """Check one column's type, nulls, ranges, enum and pattern.

    Returns the column cast to its Arrow type with bad values as null, or None
    when the column as a whole has the wrong type.
    """
    name, n = col.name, len(arr)
    if isinstance(arr, pa.ChunkedArray):
        arr = arr.combine_chunks()
    if pa.types.is_dictionary(arr.type):
        arr = arr.dictionary_decode()
    if not _accepts(col, arr.type):
        report.add(
            Failure(
                table,
                name,
                None,
                "type",
                f"{name} holds {arr.type} values; expected {col.kind} ({col.arrow_type})",
            )
        )
        return None
    null = pc.is_null(arr, nan_is_null=True).to_numpy(zero_copy_only=False) & ~pre_bad
    bad = pre_bad.copy()
    values: np.ndarray | None = None
    if pa.types.is_null(arr.type):
        out = pa.nulls(n, col.pa_type)
    elif col.kind in ("integer", "number"):
        values = arr.cast(pa.float64(), safe=False).to_numpy(zero_copy_only=False)
        if pa.types.is_integer(arr.type):
            exact = pc.fill_null(arr, 0).to_numpy(zero_copy_only=False)
        else:
            exact = values
        finite = np.isfinite(values)
        inf = ~null & ~bad & ~finite
        rows = np.flatnonzero(inf)
        report.add_rows(
            table,
            name,
            "type",
            rows,
            lambda i: f"{name} = {_fmt(values[rows[i]])} is not a finite number",
        )
        bad |= inf
        if col.kind == "integer":
            frac = ~null & ~bad & (np.trunc(np.where(finite, values, 0)) != values)
            info = np.iinfo(col.pa_type.to_pandas_dtype())
            wide = ~null & ~bad & ~frac & ((exact < info.min) | (exact > info.max))
            rows = np.flatnonzero(frac)
            report.add_rows(
                table,
                name,
                "type",
                rows,
                lambda i: f"{name} = {_fmt(values[rows[i]])} is not an integer",
            )
            rows2 = np.flatnonzero(wide)
            report.add_rows(
                table,
                name,
                "type",
                rows2,
                lambda i: f"{name} = {_fmt(exact[rows2[i]])} does not fit {col.arrow_type}",
            )
            bad |= frac | wide
            clean = np.where(bad | null, 0, exact).astype(col.pa_type.to_pandas_dtype())
        else:
            clean = values
        out = pa.array(clean, type=col.pa_type, mask=bad | null)
    else:
        out = arr.cast(col.pa_type)
        if bad.any():
            out = pc.if_else(pa.array(bad), pa.nulls(n, col.pa_type), out)
    good = ~null & ~bad
    if not col.nullable:
        rows = np.flatnonzero(null)
        report.add_rows(
            table,
            name,
            "null",
            rows,
            lambda i: f"{name} is missing; the column does not allow missing values",
        )
    if values is not None:
        _check_range(report, table, col, values, good)
    if col.enum is not None:
        inside = pc.fill_null(pc.is_in(out, value_set=pa.array(col.enum, pa.string())), True)
        rows = np.flatnonzero(good & ~inside.to_numpy(zero_copy_only=False))
        allowed = ", ".join(col.enum)
        report.add_rows(
            table,
            name,
            "enum",
            rows,
            lambda i: f"{name} = {out[int(rows[i])].as_py()!r} is not one of: {allowed}",
        )
    if col.pattern is not None:
        match = pc.fill_null(pc.match_substring_regex(out, col.pattern), True)
        rows2 = np.flatnonzero(good & ~match.to_numpy(zero_copy_only=False))
        report.add_rows(
            table,
            name,
            "pattern",
            rows2,
            lambda i: f"{name} = {out[int(rows2[i])].as_py()!r} does not match {col.pattern}",
        )
    return out


def _check_range(
    report: Report, table: str, col: Column, values: np.ndarray, good: np.ndarray
) -> None:
    name = col.name
    if col.minimum is not None:
        rows = np.flatnonzero(good & (values < col.minimum))
        report.add_rows(
            table,
            name,
            "minimum",
            rows,
            lambda i: f"{name} = {_fmt(values[rows[i]])} is below the minimum {_fmt(col.minimum)}",
        )
    if col.exclusive_minimum is not None:
        rows2 = np.flatnonzero(good & (values <= col.exclusive_minimum))
        report.add_rows(
            table,
            name,
            "minimum",
            rows2,
            lambda i: (
                f"{name} = {_fmt(values[rows2[i]])} is not greater than {_fmt(col.exclusive_minimum)}"
            ),
        )
    if col.maximum is not None:
        rows3 = np.flatnonzero(good & (values > col.maximum))
        report.add_rows(
            table,
            name,
            "maximum",
            rows3,
            lambda i: f"{name} = {_fmt(values[rows3[i]])} is above the maximum {_fmt(col.maximum)}",
        )


def _check_key(report: Report, table: str, key: Sequence[str], arrays: dict[str, pa.Array]) -> None:
    if not key or any(k not in arrays for k in key):
        return
    frame = pd.DataFrame({k: arrays[k].to_numpy(zero_copy_only=False) for k in key})
    dup = frame.duplicated(keep="first").to_numpy()
    rows = np.flatnonzero(dup)
    if rows.size == 0:
        return
    codes = frame.groupby(list(key), sort=False, dropna=False).ngroup().to_numpy()
    _, first = np.unique(codes, return_index=True)
    label = ", ".join(key)

    def message(i: int) -> str:
        r = rows[i]
        shown = ", ".join(_fmt(v) for v in frame.iloc[r].tolist())
        return f"duplicate key ({label}) = ({shown}); first at row {first[codes[r]]}"

    report.add_rows(table, ",".join(key), "duplicate-key", rows, message)


def _column_names(data: pd.DataFrame | pa.Table) -> list[str]:
    if isinstance(data, pd.DataFrame):
        return [str(c) for c in data.columns]
    return list(data.column_names)


def _validate_into(
    report: Report, table: str, data: pd.DataFrame | pa.Table
) -> dict[str, pa.Array]:
    """Validate one table into ``report``; return its usable columns, cast to schema types."""
    _check_table_name(table)
    if isinstance(data, pa.RecordBatch):
        data = pa.Table.from_batches([data])
    if not isinstance(data, pd.DataFrame | pa.Table):
        raise TypeError(
            f"expected a pandas DataFrame or a pyarrow Table, got {type(data).__name__}"
        )
    names = _column_names(data)
    cols = _columns(table)
    known = {c.name for c in cols}
    for name in dict.fromkeys(names):
        times = names.count(name)
        if name not in known:
            report.add(
                Failure(
                    table,
                    name,
                    None,
                    "extra-column",
                    f"column {name!r} is not in the {table} schema",
                )
            )
        elif times > 1:
            report.add(
                Failure(table, name, None, "extra-column", f"column {name!r} appears {times} times")
            )
    usable: dict[str, pa.Array] = {}
    for col in cols:
        if col.name not in names:
            report.add(
                Failure(
                    table,
                    col.name,
                    None,
                    "missing-column",
                    f"column {col.name!r} ({col.arrow_type}) is missing",
                )
            )
            continue
        pos = names.index(col.name)
        if isinstance(data, pd.DataFrame):
            arr, pre_bad = _series_to_arrow(report, table, col, data.iloc[:, pos])
        else:
            arr, pre_bad = data.column(pos), np.zeros(data.num_rows, dtype=bool)
        if arr is not None:
            out = _check_values(report, table, col, arr, pre_bad)
            if out is not None:
                usable[col.name] = out
    _check_key(report, table, _load(table)["x-primaryKey"], usable)
    return usable


def validate_table(
    table: str, data: pd.DataFrame | pa.Table, *, max_rows: int = MAX_ROWS
) -> Report:
    """Validate one table against its schema, collecting every failure.

    Checks missing and extra columns, types (integer columns must hold whole
    numbers, number columns finite numbers), missing values in non-nullable
    columns (NaN counts as missing), ranges, enums, patterns and duplicate
    primary keys.

    Args:
        table: One of :data:`TABLES`.
        data: The table as a pandas DataFrame or a pyarrow Table.
        max_rows: Failing rows listed per (table, column, rule); the rest are counted.

    Returns:
        A :class:`Report`; rows are 0-based positions in ``data``.

    Example:
        >>> report = validate_table("tracks", pd.DataFrame({"frame": [0]}))
        >>> report.by_rule()["missing-column"]
        17
    """
    report = Report(max_rows)
    _validate_into(report, table, data)
    return report


# --------------------------------------------------------------------------- recordings


def _numbers(arrays: dict[str, pa.Array], name: str) -> np.ndarray | None:
    arr = arrays.get(name)
    return (
        None if arr is None else arr.cast(pa.float64(), safe=False).to_numpy(zero_copy_only=False)
    )


def _scalar(arrays: dict[str, pa.Array] | None, name: str) -> Any:
    if arrays is None or name not in arrays or len(arrays[name]) != 1:
        return None
    return arrays[name][0].as_py()


def _check_tracks_vs_meta(
    report: Report, tracks: dict[str, pa.Array], meta: dict[str, pa.Array]
) -> None:
    tid, mid = _numbers(tracks, "trackId"), _numbers(meta, "trackId")
    if tid is None or mid is None:
        logger.debug("skipping tracks/tracksMeta checks: trackId is unusable")
        return
    valid = ~np.isnan(tid)
    rows = pd.DataFrame({"trackId": tid[valid], "row": np.flatnonzero(valid)})
    aggs: dict[str, tuple[str, str]] = {"rows": ("row", "size"), "first": ("row", "min")}
    frame = _numbers(tracks, "frame")
    if frame is not None:
        rows["frame"] = frame[valid]
        aggs |= {"fmin": ("frame", "min"), "fmax": ("frame", "max")}
    if "interpolated" in tracks:
        detected = pc.fill_null(pc.invert(tracks["interpolated"]), False).to_numpy(
            zero_copy_only=False
        )
        rows["det"] = detected[valid]
        aggs["det"] = ("det", "sum")
    stats = rows.groupby("trackId", sort=True).agg(**aggs)
    ids = stats.index.to_numpy()
    known = mid[~np.isnan(mid)]

    unknown = stats[~np.isin(ids, known)]
    u_id, u_n, u_first = (
        unknown.index.to_numpy(),
        unknown["rows"].to_numpy(),
        unknown["first"].to_numpy(),
    )
    report.add_rows(
        "tracks",
        "trackId",
        "unknown-track",
        u_first,
        lambda i: (
            f"trackId {_fmt(u_id[i])} ({u_n[i]} rows, first at row {u_first[i]}) is not in tracksMeta"
        ),
    )
    missing = np.flatnonzero(~np.isnan(mid) & ~np.isin(mid, ids))
    report.add_rows(
        "tracksMeta",
        "trackId",
        "missing-track",
        missing,
        lambda i: f"track {_fmt(mid[missing[i]])} has no rows in tracks",
    )
    mrow = np.flatnonzero(~np.isnan(mid) & np.isin(mid, ids))
    matched = stats.reindex(mid[mrow])
    checks = [("numFrames", "rows", "count-mismatch", "{v} but tracks has {s} rows for it")]
    if frame is not None:
        checks += [
            ("initialFrame", "fmin", "frame-range", "{v} but its first frame in tracks is {s}"),
            ("finalFrame", "fmax", "frame-range", "{v} but its last frame in tracks is {s}"),
        ]
    if "det" in aggs:
        checks.append(
            (
                "numDetections",
                "det",
                "count-mismatch",
                "{v} but {s} of its rows in tracks have interpolated = false",
            )
        )
    for column, stat, rule, text in checks:
        got = _numbers(meta, column)
        if got is None:
            continue
        want = matched[stat].to_numpy(dtype=float)
        have = got[mrow]
        off = np.flatnonzero(~np.isnan(have) & ~np.isnan(want) & (have != want))
        bad, h, w = mrow[off], have[off], want[off]
        report.add_rows(
            "tracksMeta",
            column,
            rule,
            bad,
            lambda i, column=column, text=text, bad=bad, h=h, w=w: (
                f"track {_fmt(mid[bad[i]])}: {column} = " + text.format(v=_fmt(h[i]), s=_fmt(w[i]))
            ),
        )


def _check_recording_row(
    report: Report,
    rec: dict[str, pa.Array],
    meta: dict[str, pa.Array] | None,
    meta_rows: int | None,
) -> None:
    frame_rate, num_frames = _scalar(rec, "frameRate"), _scalar(rec, "numFrames")
    duration = _scalar(rec, "duration")
    if (
        frame_rate is not None
        and frame_rate > 0
        and num_frames is not None
        and duration is not None
    ):
        expected = num_frames / frame_rate
        if abs(duration - expected) > TIME_TOLERANCE_S:
            report.add(
                Failure(
                    "recordingMeta",
                    "duration",
                    0,
                    "time-mismatch",
                    f"duration = {_fmt(duration)} s but numFrames {num_frames} / frameRate "
                    f"{_fmt(frame_rate)} Hz = {_fmt(expected)} s",
                )
            )
    if meta_rows is None:
        return
    num_tracks = _scalar(rec, "numTracks")
    if num_tracks is not None and num_tracks != meta_rows:
        report.add(
            Failure(
                "recordingMeta",
                "numTracks",
                0,
                "count-mismatch",
                f"numTracks = {num_tracks} but tracksMeta has {meta_rows} rows",
            )
        )
    if meta is None or "class" not in meta:
        return
    classes = meta["class"].drop_null().to_numpy(zero_copy_only=False).astype(str)
    names, found = np.unique(classes, return_counts=True)
    counts = dict(zip(names.tolist(), found.tolist(), strict=True))
    for column, cls in _CLASS_COUNTS:
        stated = _scalar(rec, column)
        if stated is not None and stated != counts.get(cls, 0):
            report.add(
                Failure(
                    "recordingMeta",
                    column,
                    0,
                    "count-mismatch",
                    f"{column} = {stated} but tracksMeta has {counts.get(cls, 0)} track(s) of class {cls}",
                )
            )


def _check_tracks_vs_recording(
    report: Report, tracks: dict[str, pa.Array], rec: dict[str, pa.Array]
) -> None:
    frame, time = _numbers(tracks, "frame"), _numbers(tracks, "time")
    if frame is None:
        return
    num_frames = _scalar(rec, "numFrames")
    if num_frames is not None:
        rows = np.flatnonzero(~np.isnan(frame) & (frame >= num_frames))
        report.add_rows(
            "tracks",
            "frame",
            "frame-range",
            rows,
            lambda i: (
                f"frame {_fmt(frame[rows[i]])} is not below recordingMeta.numFrames = {num_frames}"
            ),
        )
    frame_rate = _scalar(rec, "frameRate")
    if time is not None and frame_rate and np.isfinite(frame_rate) and frame_rate > 0:
        expected = frame / frame_rate
        rows2 = np.flatnonzero(
            ~np.isnan(time) & ~np.isnan(expected) & (np.abs(time - expected) > TIME_TOLERANCE_S)
        )
        report.add_rows(
            "tracks",
            "time",
            "time-mismatch",
            rows2,
            lambda i: (
                f"time = {_fmt(time[rows2[i]])} s but frame {_fmt(frame[rows2[i]])} / frameRate "
                f"{_fmt(frame_rate)} Hz = {_fmt(expected[rows2[i]])} s"
            ),
        )


def _read_table(report: Report, folder: Path, table: str) -> pa.Table | None:
    path = folder / f"{table}.parquet"
    if not path.is_file():
        where = "does not exist" if not folder.is_dir() else "has no such file"
        report.add(
            Failure(table, None, None, "missing-table", f"{path} not found: the folder {where}")
        )
        return None
    try:
        return pq.read_table(path)
    except (pa.ArrowException, OSError, ValueError) as exc:
        report.add(
            Failure(table, None, None, "unreadable", f"{path} cannot be read as Parquet: {exc}")
        )
        return None


def validate_recording(folder: str | Path, *, max_rows: int = MAX_ROWS) -> Report:
    """Validate the three tables of a recording folder and their consistency.

    Reads ``tracks.parquet``, ``tracksMeta.parquet`` and ``recordingMeta.parquet``
    (a missing or unreadable file is a failure, not an exception), validates
    each with :func:`validate_table`, then cross-checks them: track ids known
    to both tables, numFrames/numDetections/initialFrame/finalFrame against
    the track's rows, numTracks and the class counts against tracksMeta,
    frames below numFrames, time = frame / frameRate within
    :data:`TIME_TOLERANCE_S` and duration = numFrames / frameRate.

    Args:
        folder: The recording folder.
        max_rows: Failing rows listed per (table, column, rule).

    Returns:
        A :class:`Report`.

    Example:
        >>> validate_recording("/nonexistent").by_rule()
        {'missing-table': 3}
    """
    folder = Path(folder)
    report = Report(max_rows)
    frames = {table: _read_table(report, folder, table) for table in TABLES}
    _validate_frames_into(report, frames)
    # Optional per-recording tables (frames.parquet) are checked when present.
    for table in EXTRA_TABLES:
        if (folder / f"{table}.parquet").is_file():
            data = _read_table(report, folder, table)
            if data is not None:
                _validate_into(report, table, data)
    return report


def validate_tables(
    frames: dict[str, pd.DataFrame | pa.Table | None], *, max_rows: int = MAX_ROWS
) -> Report:
    """Validate a recording's tables held in memory, and their consistency.

    The same checks as :func:`validate_recording`, for tables that were read
    some other way (CSV, a database). A table that is None or absent is
    skipped, not reported: the caller reports why it is missing.

    Example:
        >>> validate_tables({"tracksMeta": pd.DataFrame({"trackId": [1]})}).by_rule()["missing-column"]
        22
    """
    report = Report(max_rows)
    _validate_frames_into(report, frames)
    return report


def _validate_frames_into(report: Report, frames: dict[str, pd.DataFrame | pa.Table | None]) -> None:
    usable: dict[str, dict[str, pa.Array]] = {}
    num_rows: dict[str, int] = {}
    for table in TABLES:
        data = frames.get(table)
        if data is not None:
            usable[table] = _validate_into(report, table, data)
            num_rows[table] = len(data) if isinstance(data, pd.DataFrame) else data.num_rows
    tracks, meta, rec = usable.get("tracks"), usable.get("tracksMeta"), usable.get("recordingMeta")
    if tracks is not None and meta is not None:
        _check_tracks_vs_meta(report, tracks, meta)
    if rec is not None:
        if num_rows["recordingMeta"] != 1:
            report.add(
                Failure(
                    "recordingMeta",
                    None,
                    None,
                    "count-mismatch",
                    f"recordingMeta has {num_rows['recordingMeta']} rows; expected exactly 1",
                )
            )
        else:
            _check_recording_row(report, rec, meta, num_rows.get("tracksMeta"))
            _check_frames_vs_recording(report, num_rows.get("frames"), rec)
            if tracks is not None:
                _check_tracks_vs_recording(report, tracks, rec)


def _check_frames_vs_recording(
    report: Report, frames_rows: int | None, rec: dict[str, pa.Array]
) -> None:
    """frames.parquet, when present, has one row per frame of the recording."""
    if frames_rows is None or "numFrames" not in rec:
        return
    stated = rec["numFrames"][0].as_py()
    if stated is not None and stated != frames_rows:
        report.add(
            Failure(
                "frames",
                None,
                None,
                "count-mismatch",
                f"frames has {frames_rows} rows but recordingMeta.numFrames = {stated}; "
                "expected one row per frame",
            )
        )


def _is_recording(folder: Path) -> bool:
    return any((folder / f"{t}.parquet").is_file() for t in TABLES)


def validate_path(path: str | Path, *, max_rows: int = MAX_ROWS) -> Report:
    """Validate a recording folder, a dataset folder of recordings, or one table file.

    A recording folder holds any of ``tracks.parquet``, ``tracksMeta.parquet``
    and ``recordingMeta.parquet``. A dataset folder's immediate subfolders are
    recordings; their failures name tables as ``<subfolder>/<table>``. A
    ``<table>.parquet`` file is validated alone, without cross-checks.

    Args:
        path: The folder or file.
        max_rows: Failing rows listed per (table, column, rule) and recording.

    Returns:
        A :class:`Report`; a ``missing-table`` failure on table ``recording``
        when the path holds no recording.

    Example:
        >>> validate_path("/nonexistent").failures[0].rule
        'missing-table'
    """
    path = Path(path)
    report = Report(max_rows)
    if path.is_file() and path.suffix == ".parquet" and path.stem in TABLES + EXTRA_TABLES:
        data = _read_table(report, path.parent, path.stem)
        if data is not None:
            _validate_into(report, path.stem, data)
        return report
    if path.is_dir():
        if _is_recording(path):
            return validate_recording(path, max_rows=max_rows)
        subs = sorted(p for p in path.iterdir() if p.is_dir() and _is_recording(p))
        for sub in subs:
            report.extend(validate_recording(sub, max_rows=max_rows), prefix=sub.name)
        if subs:
            return report
    files = ", ".join(f"{t}.parquet" for t in TABLES)
    state = "does not exist" if not path.exists() else "holds no recording"
    report.add(
        Failure(
            "recording",
            None,
            None,
            "missing-table",
            f"{path} {state}: expected a recording folder with {files}, a dataset folder whose "
            "subfolders are recordings, or one of those .parquet files",
        )
    )
    return report


