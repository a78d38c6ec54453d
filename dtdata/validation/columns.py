"""CSV drops (highD, inD, NGSIM): each column against its :class:`Spec`, and the checks in the files' words.

:func:`read_csv_checked` reads a CSV file as text and checks every column
(presence, type, range, the format's sentinels), turning bad cells into NaN
or None and each into a failure at its row. Rows are 0-based data rows:
line ``row + 2`` of a file with a header, which the messages also give
(``row + 1`` in a headerless file). The helpers below word the shared
checks of :mod:`dtdata.validation.checks` for such files.

Example:
    >>> r = Report(); read_csv_checked(r, Path("/nonexistent.csv"), "01_tracks.csv", [Spec("id")]) is None
    True
    >>> r.by_rule()
    {'missing-table': 1}
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from dtdata.validation.checks import (
    check_count,
    check_frames_within,
    check_tracks_vs_meta,
    duplicate_rows,
    first_row_per_track,
    numbers,
    per_track,
)
from dtdata.validation.report import Failure, Report

__all__ = [
    "Spec",
    "RECORDING_FILES",
    "read_csv_text",
    "read_csv_checked",
    "first_line",
    "check_unique",
    "check_tracks_meta",
    "check_frames_past",
    "check_stated",
]

#: The per-recording files of a highD or inD drop, after the ``NN_`` prefix.
RECORDING_FILES = ("tracks.csv", "tracksMeta.csv", "recordingMeta.csv")


@dataclass(frozen=True)
class Spec:
    """One column of an external format.

    Attributes:
        name: Column name as the format spells it.
        kind: ``integer``, ``number`` or ``string``.
        unit: Unit of the values, for messages.
        minimum, maximum: Allowed range (sentinels exempt).
        sentinels: Values that mean "none" (0 for a missing neighbour, -1 ...).
        allowed: Allowed values, if restricted.
        required: Whether the column must be present.
        nullable: Whether an empty cell is allowed.
        exclusive_minimum: Whether ``minimum`` itself is excluded.
    """

    name: str
    kind: str = "number"
    unit: str = ""
    minimum: float | None = None
    maximum: float | None = None
    sentinels: tuple[float, ...] = ()
    allowed: tuple[str | int, ...] | None = None
    required: bool = True
    nullable: bool = False
    exclusive_minimum: bool = False


def read_csv_text(report: Report, path: Path, label: str, **options: Any) -> pd.DataFrame | None:
    """A CSV file as text cells (nothing read as missing), or None with a ``missing-table`` or ``unreadable`` failure.

    Args:
        report: Where the failures go, named ``label``.
        path: The file.
        label: Its name in the report (``01_tracks.csv``, ``tracks.csv``).
        **options: More :func:`pandas.read_csv` arguments (``header``, ``names``, ``sep``, ``engine``).
    """
    if not path.is_file():
        report.add(Failure(label, None, None, "missing-table", f"{path} not found"))
        return None
    try:
        return pd.read_csv(path, dtype=str, keep_default_na=False, **options)
    except (ValueError, OSError, UnicodeDecodeError) as exc:
        report.add(Failure(label, None, None, "unreadable", f"{path} cannot be read as CSV: {exc}"))
        return None


def read_csv_checked(
    report: Report,
    path: Path,
    label: str,
    specs: Sequence[Spec],
    *,
    ignore_case: bool = False,
    names: Sequence[str] | None = None,
    sep: str = ",",
) -> pd.DataFrame | None:
    """Read a CSV and check every column against its :class:`Spec`.

    Bad cells become NaN (numbers) or None (text) in the result; each is a
    failure at its row. Unknown columns are ``extra-column`` failures.

    Args:
        report: Where the failures go, named ``label``.
        path: The file.
        label: Its name in the report.
        specs: The format's columns.
        ignore_case: Accept a column name that matches only when case is
            ignored, with a ``column-case`` warning (NGSIM).
        names: Column names of a file without a header line; its rows
            start at line 1 (``line row + 1`` in messages instead of ``row + 2``).
        sep: The separator (a regular expression other than ``,``).

    Returns:
        The checked columns (``attrs["first_line"]`` is the line of row 0),
        or None when the file is missing or cannot be read at all.
    """
    raw = read_csv_text(
        report,
        path,
        label,
        skipinitialspace=True,
        header=None if names is not None else "infer",
        names=list(names) if names is not None else None,
        sep=sep,
        engine="python" if sep != "," else "c",
    )
    if raw is None:
        return None
    by_name = {s.name: s for s in specs}
    lower = {s.name.lower(): s.name for s in specs}
    rename = {}
    for name in raw.columns:
        stripped = str(name).strip()
        if stripped in by_name:
            rename[name] = stripped
        elif ignore_case and stripped.lower() in lower:
            canon = lower[stripped.lower()]
            rename[name] = canon
            report.add(
                Failure(label, str(name), None, "column-case", f"column {name!r} read as {canon!r} (case differs)")
            )
        else:
            report.add(Failure(label, str(name), None, "extra-column", f"column {name!r} is not a known column"))
    raw = raw.rename(columns=rename)
    first = 1 if names is not None else 2
    out: dict[str, pd.Series] = {}
    for spec in specs:
        if spec.name not in raw.columns:
            if spec.required:
                report.add(
                    Failure(label, spec.name, None, "missing-column", f"column {spec.name!r} ({spec.kind}) is missing")
                )
            continue
        col = raw[spec.name]
        if isinstance(col, pd.DataFrame):  # the name appears twice
            report.add(Failure(label, spec.name, None, "extra-column", f"column {spec.name!r} appears more than once"))
            col = col.iloc[:, 0]
        out[spec.name] = _check_column(report, label, spec, col.str.strip(), first)
    result = pd.DataFrame(out, index=raw.index)
    result.attrs["first_line"] = first
    return result


def _check_column(report: Report, label: str, spec: Spec, text: pd.Series, first: int = 2) -> pd.Series:
    """Check one column; ``first`` is the file line of row 0 (2 below a header)."""
    name = spec.name
    empty = (text == "").to_numpy()
    if not spec.nullable:
        rows = np.flatnonzero(empty)
        report.add_rows(label, name, "null", rows, lambda i: f"{name} is empty (line {rows[i] + first})")
    if spec.kind == "string":
        values = text.where(~empty, None)
        if spec.allowed is not None:
            bad = np.flatnonzero(~empty & ~text.isin([str(a) for a in spec.allowed]).to_numpy())
            report.add_rows(
                label, name, "enum", bad,
                lambda i: f"{name} = {text.iloc[bad[i]]!r} (line {bad[i] + first}) is not one of: "
                + ", ".join(map(str, spec.allowed or ())),
            )  # fmt: skip
        return values
    values = pd.to_numeric(text.where(~empty, None), errors="coerce").to_numpy(dtype=float)
    bad_type = ~empty & ~np.isfinite(values)
    rows = np.flatnonzero(bad_type)
    report.add_rows(
        label, name, "type", rows,
        lambda i: f"{name} = {text.iloc[rows[i]]!r} (line {rows[i] + first}) is not a finite {spec.kind}",
    )  # fmt: skip
    values = np.where(bad_type, np.nan, values)
    ok = np.isfinite(values)
    if spec.kind == "integer":
        frac = ok & (np.trunc(np.where(ok, values, 0)) != values)
        rows2 = np.flatnonzero(frac)
        report.add_rows(
            label, name, "type", rows2,
            lambda i: f"{name} = {text.iloc[rows2[i]]} (line {rows2[i] + first}) is not an integer",
        )  # fmt: skip
        values = np.where(frac, np.nan, values)
        ok &= ~frac
    real = ok & ~np.isin(values, spec.sentinels)
    unit = f" {spec.unit}" if spec.unit else ""
    if spec.minimum is not None:
        low = real & ((values <= spec.minimum) if spec.exclusive_minimum else (values < spec.minimum))
        word = "not above" if spec.exclusive_minimum else "below"
        # Below a non-negative minimum in a column with sentinels: a wrong "none" marker.
        wrong_none = low & (values < 0) & bool(spec.sentinels) & (spec.minimum >= 0)
        rows3 = np.flatnonzero(low & ~wrong_none)
        report.add_rows(
            label, name, "minimum", rows3,
            lambda i: f"{name} = {values[rows3[i]]:g}{unit} (line {rows3[i] + first}) is {word} the minimum "
            f"{spec.minimum:g}",
        )  # fmt: skip
        rows3b = np.flatnonzero(wrong_none)
        marks = ", ".join(f"{v:g}" for v in spec.sentinels)
        report.add_rows(
            label, name, "sentinel", rows3b,
            lambda i: f"{name} = {values[rows3b[i]]:g}{unit} (line {rows3b[i] + first}) is neither a value >= "
            f"{spec.minimum:g} nor the format's 'none' marker ({marks})",
        )  # fmt: skip
    if spec.maximum is not None:
        rows4 = np.flatnonzero(real & (values > spec.maximum))
        report.add_rows(
            label, name, "maximum", rows4,
            lambda i: f"{name} = {values[rows4[i]]:g}{unit} (line {rows4[i] + first}) is above the maximum {spec.maximum:g}",
        )  # fmt: skip
    if spec.allowed is not None:
        rows5 = np.flatnonzero(ok & ~np.isin(values, np.array(spec.allowed, dtype=float)))
        report.add_rows(
            label, name, "enum", rows5,
            lambda i: f"{name} = {values[rows5[i]]:g} (line {rows5[i] + first}) is not one of: "
            + ", ".join(map(str, spec.allowed or ())),
        )  # fmt: skip
    return pd.Series(values, index=text.index)


# --------------------------------------------------------------------------- cross-table checks, in lines


def first_line(df: pd.DataFrame) -> int:
    """The file line of data row 0: 2 below a header, 1 in a headerless file.

    Example:
        >>> first_line(pd.DataFrame())
        2
    """
    return int(df.attrs.get("first_line", 2))


def check_unique(report: Report, label: str, df: pd.DataFrame, key: Sequence[str]) -> None:
    """``duplicate-key`` at each row whose (complete) key appeared on an earlier line.

    Args:
        report: Where the failures go.
        label: The file as the report names it.
        df: The file, as :func:`read_csv_checked` returns it.
        key: The key columns (not checked when one is absent).

    Example:
        >>> r = Report(); check_unique(r, "01_tracks.csv", pd.DataFrame({"id": [1.0, 1.0]}), ("id",))
        >>> r.failures[0].message
        'duplicate (id) = (1) at line 3'
    """
    if not all(k in df for k in key):
        return
    frame = df[list(key)]
    dup, _ = duplicate_rows(frame, skip_missing=True)
    report.add_rows(
        label,
        ",".join(key),
        "duplicate-key",
        dup,
        lambda i: f"duplicate ({', '.join(key)}) = ({', '.join(f'{v:g}' for v in frame.iloc[dup[i]])}) "
        f"at line {dup[i] + first_line(df)}",
    )


class _Lines:
    """The wording of the tracks/tracksMeta failures of a CSV drop."""

    _WHAT = {"numFrames": "number of rows", "initialFrame": "first frame", "finalFrame": "last frame"}

    def __init__(self, labels: tuple[str, str], tid: str) -> None:
        self.labels, self.tid = labels, tid

    def unknown(self, track: float, rows: int, first: int) -> str:
        return f"{self.tid} {track:g} (first at line {first + 2}) is not in {self.labels[1]}"

    def missing(self, track: float) -> str:
        return f"track {track:g} has no rows in {self.labels[0]}"

    def mismatch(self, track: float, column: str, stated: float, found: float) -> str:
        return f"track {track:g}: {column} = {stated:g} but {self.labels[0]} has {found:g} as its {self._WHAT[column]}"


def check_tracks_meta(
    report: Report,
    labels: tuple[str, str],
    tracks: pd.DataFrame,
    meta: pd.DataFrame,
    *,
    tid: str,
    mid: str,
    frame: str,
    sizes: Sequence[tuple[str, str]] = (),
    lifetime: str | None = None,
) -> None:
    """Track ids in both files; numFrames, initialFrame, finalFrame, sizes and lifetime against the rows.

    Args:
        report: Where the failures go.
        labels: (tracks file, tracksMeta file) as the report names them.
        tracks: The tracks file, as :func:`read_csv_checked` returns it.
        meta: The tracksMeta file.
        tid: The track id column of tracks.
        mid: The track id column of tracksMeta.
        frame: The frame column of tracks.
        sizes: (tracks column, tracksMeta column) pairs that must agree per track.
        lifetime: A tracks column that must be ``frame - initialFrame`` (inD).
    """
    t_label, m_label = labels
    ids, frames = numbers(tracks, tid), numbers(tracks, frame)
    meta_ids = numbers(meta, mid)
    if ids is None or meta_ids is None:
        return
    check_tracks_vs_meta(report, labels, (tid, mid), per_track(ids, frames), meta, _Lines(labels, tid))
    for t_col, m_col in sizes:
        tv, mv = numbers(tracks, t_col), numbers(meta, m_col)
        if tv is None or mv is None:
            continue
        per_id = pd.Series(mv, index=meta_ids).groupby(level=0).first()
        expect = pd.Series(ids).map(per_id).to_numpy(float)
        diff = np.abs(tv - expect)
        off = np.flatnonzero(np.isfinite(diff) & (diff > 0.01 + 1e-3 * np.abs(expect)))
        first_off = first_row_per_track(off, ids)
        report.add_rows(
            t_label, t_col, "size-mismatch", first_off,
            lambda i, t_col=t_col, m_col=m_col, f=first_off, tv=tv, expect=expect: (
                f"track {ids[f[i]]:g}: {t_col} = {tv[f[i]]:g} at line {f[i] + 2} but {m_label}.{m_col} = "
                f"{expect[f[i]]:g}"
            ),
        )  # fmt: skip
    if lifetime is not None and frames is not None:
        lt = numbers(tracks, lifetime)
        first = pd.Series(numbers(meta, "initialFrame") if "initialFrame" in meta else np.nan, index=meta_ids)
        expect = pd.Series(ids).map(first.groupby(level=0).first()).to_numpy(float)
        if lt is not None:
            bad = np.flatnonzero(np.isfinite(lt) & np.isfinite(expect) & (lt != frames - expect))
            report.add_rows(
                t_label, lifetime, "frame-range", bad,
                lambda i: f"{lifetime} = {lt[bad[i]]:g} but frame - initialFrame = {frames[bad[i]] - expect[bad[i]]:g}",
            )  # fmt: skip


def check_stated(report: Report, label: str, column: str, stated: float | None, actual: int, what: str) -> None:
    """``count-mismatch`` when recordingMeta's ``column`` states another count than the files give.

    Args:
        report: Where the failure goes.
        label: The recordingMeta file as the report names it.
        column: The column that states the count.
        stated: Its value (None: unknown, not checked).
        actual: The count found.
        what: What was counted, for the message (``Car tracks``).

    Example:
        >>> r = Report(); check_stated(r, "01_recordingMeta.csv", "numCars", 3.0, 2, "Car tracks")
        >>> r.failures[0].message
        'numCars = 3 but Car tracks = 2'
    """
    if stated is not None:
        check_count(report, label, column, stated, actual, f"{column} = {stated:g} but {what} = {actual}")


def check_frames_past(
    report: Report, label: str, frames: np.ndarray | None, last: float | None, what: str, column: str = "frame"
) -> None:
    """``frame-range`` at each row whose ``column`` lies past the recording's last frame.

    Args:
        report: Where the failures go.
        label: The file as the report names it.
        frames: The column's values (None: not checked).
        last: The recording's last frame (None: unknown, not checked).
        what: How ``last`` was found, for the message (``duration x frameRate``).
        column: The column reported.

    Example:
        >>> r = Report(); check_frames_past(r, "01_tracks.csv", np.array([1.0, 30]), 25, "duration x frameRate")
        >>> r.failures[0].message
        "frame 30 (line 3) is past the recording's last frame 25 (duration x frameRate)"
    """
    check_frames_within(
        report, label, column, frames, last,
        lambda r: f"{column} {frames[r]:g} (line {r + 2}) is past the recording's last frame {last:g} ({what})",
    )  # fmt: skip


# --------------------------------------------------------------------------- finding the files


def read_csv_recording(
    report: Report,
    folder: Path,
    prefix: str,
    specs: dict[str, Sequence[Spec]],
    *,
    tid: str,
    sizes: Sequence[tuple[str, str]] = (),
    lifetime: str | None = None,
) -> tuple[dict[str, str], pd.DataFrame | None, pd.DataFrame | None, pd.DataFrame | None]:
    """A highD-style recording ``<prefix>_{tracks,tracksMeta,recordingMeta}.csv``, read and checked.

    Each file is read against its column specs; track ids (and frames) must
    be unique, and tracks and tracksMeta must agree
    (:func:`check_tracks_meta`). Returns the file names by table and the
    three tables (None where a file is missing or unreadable).
    """
    labels = {t: f"{prefix}_{t}.csv" for t in ("tracks", "tracksMeta", "recordingMeta")}
    tr, tm, rm = (read_csv_checked(report, folder / labels[t], labels[t], specs[t]) for t in labels)
    if tr is not None:
        check_unique(report, labels["tracks"], tr, (tid, "frame"))
    if tm is not None:
        check_unique(report, labels["tracksMeta"], tm, (tid,))
    if tr is not None and tm is not None:
        check_tracks_meta(
            report, (labels["tracks"], labels["tracksMeta"]), tr, tm, tid=tid, mid=tid, frame="frame",
            sizes=sizes, lifetime=lifetime,
        )  # fmt: skip
    return labels, tr, tm, rm
