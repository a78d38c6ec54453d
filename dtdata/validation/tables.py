"""One dtdata table against its JSON schema: columns, types, nulls, ranges, enums, patterns, keys.

:func:`check_table` adds every failure of one table to a report and returns
its usable columns, cast to the schema's Arrow types with bad values as
null, for the cross-table checks of :mod:`dtdata.validation.recording`.

Example:
    >>> import pandas as pd
    >>> validate_table("tracks", pd.DataFrame({"frame": [0]})).by_rule()["missing-column"]
    41
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.compute as pc

from dtdata.validation.checks import duplicate_rows
from dtdata.validation.report import Failure, Report
from dtdata.validation.schema import (
    _ARROW_ERRORS,
    MAX_ROWS,
    Column,
    _accepts,
    _check_table_name,
    _columns,
    _fmt,
    _load,
    may_lack,
)

__all__ = ["check_table", "validate_table"]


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
    rows, first = duplicate_rows(frame)
    label = ", ".join(key)

    def message(i: int) -> str:
        shown = ", ".join(_fmt(v) for v in frame.iloc[rows[i]].tolist())
        return f"duplicate key ({label}) = ({shown}); first at row {first[i]}"

    report.add_rows(table, ",".join(key), "duplicate-key", rows, message)


def _column_names(data: pd.DataFrame | pa.Table) -> list[str]:
    if isinstance(data, pd.DataFrame):
        return [str(c) for c in data.columns]
    return list(data.column_names)


def _written_version(data: pd.DataFrame | pa.Table) -> str | None:
    """The schema version an Arrow table was written with (its ``dtdata.schema_version``), None if unknown."""
    meta = data.schema.metadata if isinstance(data, pa.Table) else None
    version = (meta or {}).get(b"dtdata.schema_version")
    return version.decode(errors="replace") if version else None


def check_table(report: Report, table: str, data: pd.DataFrame | pa.Table) -> dict[str, pa.Array]:
    """Validate one table into ``report``; return its usable columns, cast to schema types.

    Args:
        report: Where the failures go (named ``table``).
        table: One of :data:`~dtdata.validation.schema.TABLES` or ``frames``.
        data: The table as a pandas DataFrame or a pyarrow Table.

    Returns:
        Column name -> Arrow array of the schema's type, bad values null; a
        column that is missing or of the wrong type as a whole is left out.
        A column added in a later schema version than the table was written
        with (``x-since``; :func:`~dtdata.validation.schema.may_lack`) may be
        absent without a failure.

    Raises:
        TypeError: ``data`` is neither a DataFrame nor an Arrow table.

    Example:
        >>> import pandas as pd
        >>> r = Report()
        >>> sorted(check_table(r, "tracksMeta", pd.DataFrame({"trackId": [1, 2]})))
        ['trackId']
    """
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
    version = _written_version(data)
    for col in cols:
        if col.name not in names and may_lack(col, version):
            continue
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
        table: One of :data:`~dtdata.validation.schema.TABLES` or ``frames``.
        data: The table as a pandas DataFrame or a pyarrow Table.
        max_rows: Failing rows listed per (table, column, rule); the rest are counted.

    Returns:
        A :class:`~dtdata.validation.report.Report`; rows are 0-based positions in ``data``.

    Example:
        >>> report = validate_table("tracks", pd.DataFrame({"frame": [0]}))
        >>> report.by_rule()["missing-column"]
        41
    """
    report = Report(max_rows)
    check_table(report, table, data)
    return report
