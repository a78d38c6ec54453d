"""dtdata's own layout: a recording, a build or a dataset, as Parquet or as ``dtdata export --to csv`` writes it.

On top of the schema layer (:mod:`dtdata.validation.recording`) this checks
that no table was written by a newer schema version than this dtdata reads
(then the recording is not checked further: its columns may mean something
else), the neighbour columns (ids present in that frame, preceding and
following that agree) and the physical plausibility of the motion
(:mod:`dtdata.dataset.plausibility`). In a build or dataset, failures name
tables ``<recording>/<table>``.

Example:
    >>> validate_build(Path("/nonexistent")).failures[0].table
    'recording'
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from dtdata.dataset import plausibility
from dtdata.validation.checks import NEIGHBOUR_COLUMNS, neighbour_frame, numbers_or_nan
from dtdata.validation.columns import read_csv_text
from dtdata.validation.recording import (
    check_recording,
    is_recording,
    validate_folder,
    validate_tables,
)
from dtdata.validation.report import Failure, Report
from dtdata.validation.schema import EXTRA_TABLES, MAX_ROWS, TABLES, columns, schema_version

__all__ = ["inputs", "validate_build"]


def _newer_versions(report: Report, folder: Path, prefix: str) -> bool:
    from dtdata.formats._common import newer_schema_versions

    found = newer_schema_versions(folder)
    for name, table, version in found:
        label = f"{prefix}/{name}" if prefix else name
        report.add(
            Failure(
                label, None, None, "schema-version",
                f"{folder / name}: {table} schema version {version} is newer than {schema_version(table)}, "
                "the version this dtdata reads; upgrade dtdata to validate it",
            )
        )  # fmt: skip
    return bool(found)


def _read_csv_table(report: Report, path: Path, table: str, label: str) -> pd.DataFrame | None:
    """One table of a dtdata CSV export, typed by the schema; bad cells stay text for the validator."""
    raw = read_csv_text(report, path, label)
    if raw is None:
        return None
    kinds = {c.name: c.kind for c in columns(table)}
    out = {}
    for name in raw.columns:
        text = raw[name]
        if isinstance(text, pd.DataFrame):
            text = text.iloc[:, 0]
        empty = text.str.strip() == ""
        kind = kinds.get(name, "string")
        if kind in ("integer", "number"):
            num = pd.to_numeric(text.where(~empty, None), errors="coerce")
            bad = num.isna() & ~empty
            out[name] = num if not bad.any() else text.where(bad, num).where(~empty, None).astype(object)
        elif kind == "boolean":
            flag = text.str.strip().str.lower().map({"true": True, "false": False})
            bad = flag.isna() & ~empty
            out[name] = flag.where(~bad, text).where(~empty, None).astype(object)
        else:
            out[name] = text.where(~empty, None).astype(object)
    return pd.DataFrame(out)


def _read_recording(report: Report, folder: Path, prefix: str, max_rows: int) -> list[pd.DataFrame] | None:
    """The schema layer of one recording into ``report``; its three tables for the checks on top, or None."""
    if (folder / "tracks.parquet").is_file() or not (folder / "tracks.csv").is_file():
        if not is_recording(folder):  # CSV tables without tracks.csv: no recording to read
            report.extend(validate_folder(folder, max_rows=max_rows), prefix=prefix)
            return None
        sub = Report(max_rows)
        tables = check_recording(sub, folder)
        report.extend(sub, prefix=prefix)
        if any(tables[t] is None for t in TABLES):
            return None  # missing or unreadable: reported above
        try:
            return [tables[t].to_pandas() for t in TABLES]
        except Exception:  # noqa: BLE001 - pandas cannot hold it; the schema layer above reported what it found
            return None
    sub = Report(max_rows)
    frames = {t: _read_csv_table(sub, folder / f"{t}.csv", t, f"{t}.csv") for t in TABLES}
    sub.extend(validate_tables(frames, max_rows=max_rows))
    report.extend(sub, prefix=prefix)
    if any(frames[t] is None for t in TABLES):
        return None
    tracks, meta, rec = (frames[t] for t in TABLES)
    for df in (tracks, meta):
        for col in df.columns:
            if df[col].dtype == object and col != "class":
                df[col] = pd.to_numeric(df[col], errors="coerce")
    return [tracks, meta, rec]


def _check_recording(report: Report, folder: Path, prefix: str, max_rows: int) -> None:
    if _newer_versions(report, folder, prefix):
        return
    tables = _read_recording(report, folder, prefix, max_rows)
    if tables is None:
        return
    tracks, meta, rec = tables
    label = f"{prefix}/tracks" if prefix else "tracks"
    if not {"trackId", "frame", "time", "xCenter", "yCenter"} <= set(tracks.columns):
        return
    present = {k: v for k, v in NEIGHBOUR_COLUMNS.items() if v in tracks}
    nb = neighbour_frame(tracks, "trackId", "frame", present, zero_is_none=False)
    plausibility.check_neighbours(report, label, nb, present)
    if len(rec) != 1:
        return
    c = pd.DataFrame(
        {
            "row": np.arange(len(tracks)),
            "trackId": numbers_or_nan(tracks, "trackId"),
            "frame": numbers_or_nan(tracks, "frame"),
            "time": numbers_or_nan(tracks, "time"),
            "x": numbers_or_nan(tracks, "xCenter"),
            "y": numbers_or_nan(tracks, "yCenter"),
            "speed": numbers_or_nan(tracks, "speed"),
            "ax": numbers_or_nan(tracks, "xAcceleration"),
            "ay": numbers_or_nan(tracks, "yAcceleration"),
            "heading": np.radians(numbers_or_nan(tracks, "heading")),
        }
    )
    size = meta.set_index("trackId")[["length", "width"]] if {"trackId", "length", "width"} <= set(meta) else None
    if size is not None and not size.index.duplicated().any():
        c["length"] = pd.Series(c["trackId"]).map(size["length"]).to_numpy(float)
        c["width"] = pd.Series(c["trackId"]).map(size["width"]).to_numpy(float)
    if {"trackId", "stationary"} <= set(meta) and not meta["trackId"].duplicated().any():
        standing = pd.Series(c["trackId"]).map(meta.set_index("trackId")["stationary"])
        c["stationary"] = standing.eq(True).to_numpy(bool)
    c = c[np.isfinite(c.trackId) & np.isfinite(c.time) & np.isfinite(c.x) & np.isfinite(c.y)]
    plausibility.check_motion(report, label, c, speed_column="speed", acceleration_column="xAcceleration")
    plausibility.check_overlaps(report, label, c, "xCenter")


def _holds_recording(folder: Path) -> bool:
    return any((folder / f"{t}.parquet").is_file() or (folder / f"{t}.csv").is_file() for t in TABLES)


def _recording_files(folder: Path) -> list[Path]:
    """The table files of one recording folder that :func:`validate_build` reads (Parquet, else CSV)."""
    if (folder / "tracks.parquet").is_file() or not (folder / "tracks.csv").is_file():
        names = [f"{t}.parquet" for t in TABLES + EXTRA_TABLES]
    else:
        names = [f"{t}.csv" for t in TABLES]
    return [folder / n for n in names if (folder / n).is_file()]


def inputs(path: Path) -> list[Path]:
    """The files :func:`validate_build` reads for ``path``: exactly what was named, nothing else.

    A recording folder: its tables; a build or dataset folder: the tables of
    each recording folder in it; a ``<table>.parquet`` file: that file.

    Example:
        >>> inputs(Path("/nonexistent"))
        []
    """
    if path.is_dir() and _holds_recording(path):
        return _recording_files(path)
    if path.is_dir():
        subs = sorted(p for p in path.iterdir() if p.is_dir() and _holds_recording(p))
        return [f for sub in subs for f in _recording_files(sub)]
    if path.is_file() and path.suffix == ".parquet" and path.stem in TABLES + EXTRA_TABLES:
        return [path]
    return []


def validate_build(path: Path, *, max_rows: int = MAX_ROWS) -> Report:
    """Validate a dtdata recording folder, a build or dataset folder of recordings, or one table file.

    A recording holds ``tracks``, ``tracksMeta`` and ``recordingMeta`` as
    Parquet, or as CSV. A table file is checked alone against its schema.

    Args:
        path: The folder or file.
        max_rows: Failing rows listed per (table, column, rule) and recording.

    Returns:
        A :class:`~dtdata.validation.report.Report`; a ``missing-table``
        failure on table ``recording`` when the path holds no recording.

    Example:
        >>> validate_build(Path("/nonexistent")).by_rule()
        {'missing-table': 1}
    """
    report = Report(max_rows)
    if path.is_dir() and _holds_recording(path):
        _check_recording(report, path, "", max_rows)
        return report
    subs = sorted(p for p in path.iterdir() if p.is_dir() and _holds_recording(p)) if path.is_dir() else []
    if not subs:
        report.extend(validate_folder(path, max_rows=max_rows))
        return report
    for sub in subs:
        _check_recording(report, sub, sub.name, max_rows)
    return report
