"""A dtdata recording's tables against their schemas and against each other.

:func:`validate_recording` reads ``tracks``, ``tracksMeta`` and
``recordingMeta`` (and ``frames`` when present) from a recording folder,
checks each with :func:`dtdata.validation.tables.check_table`, then
cross-checks them: track ids known to both tables,
numFrames/numDetections/initialFrame/finalFrame against the track's rows,
numTracks, the class counts and numStationaryVehicles against tracksMeta, frames below numFrames,
time = frame / frameRate within :data:`~dtdata.validation.schema.TIME_TOLERANCE_S`
and duration = numFrames / frameRate. These are the schema layer of
``dtdata validate``: :mod:`dtdata.validation.builds` adds neighbours,
physical plausibility, CSV exports and schema versions on top.

Example:
    >>> validate_recording("/nonexistent").by_rule()
    {'missing-table': 3}
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from dtdata.validation.checks import (
    check_count,
    check_frames_within,
    check_one_row,
    check_tracks_vs_meta,
    numbers,
    per_track,
    scalar,
)
from dtdata.validation.report import Failure, Report
from dtdata.validation.schema import (
    _CLASS_COUNTS,
    EXTRA_TABLES,
    MAX_ROWS,
    TABLES,
    TIME_TOLERANCE_S,
    _fmt,
)
from dtdata.validation.tables import check_table

logger = logging.getLogger(__name__)

__all__ = ["read_parquet", "check_recording", "check_tables", "validate_recording", "validate_tables", "validate_folder"]


class _Rows:
    """dtdata's wording of the tracks/tracksMeta failures (0-based rows of Parquet tables)."""

    _TEXTS = {
        "numFrames": "{v} but tracks has {s} rows for it",
        "initialFrame": "{v} but its first frame in tracks is {s}",
        "finalFrame": "{v} but its last frame in tracks is {s}",
        "numDetections": "{v} but {s} of its rows in tracks have interpolated = false",
    }

    def unknown(self, track: float, rows: int, first: int) -> str:
        return f"trackId {_fmt(track)} ({rows} rows, first at row {first}) is not in tracksMeta"

    def missing(self, track: float) -> str:
        return f"track {_fmt(track)} has no rows in tracks"

    def mismatch(self, track: float, column: str, stated: float, found: float) -> str:
        return f"track {_fmt(track)}: {column} = " + self._TEXTS[column].format(v=_fmt(stated), s=_fmt(found))


def _check_tracks_vs_meta(report: Report, tracks: dict[str, pa.Array], meta: dict[str, pa.Array]) -> None:
    tid = numbers(tracks, "trackId")
    if tid is None or "trackId" not in meta:
        logger.debug("skipping tracks/tracksMeta checks: trackId is unusable")
        return
    detected = None
    if "interpolated" in tracks:
        detected = pc.fill_null(pc.invert(tracks["interpolated"]), False).to_numpy(zero_copy_only=False)
    stats = per_track(tid, numbers(tracks, "frame"), detected)
    check_tracks_vs_meta(report, ("tracks", "tracksMeta"), ("trackId", "trackId"), stats, meta, _Rows())


def _check_recording_row(
    report: Report, rec: dict[str, pa.Array], meta: dict[str, pa.Array] | None, meta_rows: int | None
) -> None:
    frame_rate, num_frames = scalar(rec, "frameRate"), scalar(rec, "numFrames")
    duration = scalar(rec, "duration")
    if frame_rate is not None and frame_rate > 0 and num_frames is not None and duration is not None:
        expected = num_frames / frame_rate
        if abs(duration - expected) > TIME_TOLERANCE_S:
            report.add(
                Failure(
                    "recordingMeta",
                    "duration",
                    0,
                    "time-mismatch",
                    f"duration = {_fmt(duration)} s but numFrames {_fmt(num_frames)} / frameRate "
                    f"{_fmt(frame_rate)} Hz = {_fmt(expected)} s",
                )
            )
    if meta_rows is None:
        return
    stated = scalar(rec, "numTracks")
    check_count(
        report, "recordingMeta", "numTracks", stated, meta_rows,
        f"numTracks = {_fmt(stated)} but tracksMeta has {meta_rows} rows",
    )  # fmt: skip
    if meta is None:
        return
    if "stationary" in meta:
        stated = scalar(rec, "numStationaryVehicles")
        n = int(pc.sum(pc.fill_null(meta["stationary"], False)).as_py() or 0)
        check_count(
            report, "recordingMeta", "numStationaryVehicles", stated, n,
            f"numStationaryVehicles = {_fmt(stated)} but tracksMeta has {n} track(s) with stationary true",
        )  # fmt: skip
    if "class" not in meta:
        return
    classes = meta["class"].drop_null().to_numpy(zero_copy_only=False).astype(str)
    names, found = np.unique(classes, return_counts=True)
    counts = dict(zip(names.tolist(), found.tolist(), strict=True))
    for column, cls in _CLASS_COUNTS:
        stated = scalar(rec, column)
        n = counts.get(cls, 0)
        check_count(
            report, "recordingMeta", column, stated, n,
            f"{column} = {_fmt(stated)} but tracksMeta has {n} track(s) of class {cls}",
        )  # fmt: skip


def _check_tracks_vs_recording(report: Report, tracks: dict[str, pa.Array], rec: dict[str, pa.Array]) -> None:
    frame, time = numbers(tracks, "frame"), numbers(tracks, "time")
    if frame is None:
        return
    num_frames = scalar(rec, "numFrames")
    if num_frames is not None:
        check_frames_within(
            report, "tracks", "frame", frame, num_frames - 1,
            lambda r: f"frame {_fmt(frame[r])} is not below recordingMeta.numFrames = {_fmt(num_frames)}",
        )  # fmt: skip
    frame_rate = scalar(rec, "frameRate")
    if time is not None and frame_rate and frame_rate > 0:
        expected = frame / frame_rate
        rows = np.flatnonzero(~np.isnan(time) & ~np.isnan(expected) & (np.abs(time - expected) > TIME_TOLERANCE_S))
        report.add_rows(
            "tracks",
            "time",
            "time-mismatch",
            rows,
            lambda i: (
                f"time = {_fmt(time[rows[i]])} s but frame {_fmt(frame[rows[i]])} / frameRate "
                f"{_fmt(frame_rate)} Hz = {_fmt(expected[rows[i]])} s"
            ),
        )


def _check_frames_table(report: Report, frames_rows: int | None, rec: dict[str, pa.Array]) -> None:
    """frames.parquet, when present, has one row per frame of the recording."""
    stated = scalar(rec, "numFrames")
    if frames_rows is None or stated is None or stated == frames_rows:
        return
    report.add(
        Failure(
            "frames",
            None,
            None,
            "count-mismatch",
            f"frames has {frames_rows} rows but recordingMeta.numFrames = {_fmt(stated)}; expected one row per frame",
        )
    )


def check_tables(report: Report, frames: dict[str, pd.DataFrame | pa.Table | None]) -> None:
    """Validate a recording's tables into ``report``: each against its schema, then against each other.

    Args:
        report: Where the failures go, named by table.
        frames: Table name -> the table; a table that is None or absent is skipped.
    """
    usable: dict[str, dict[str, pa.Array]] = {}
    num_rows: dict[str, int] = {}
    for table in TABLES:
        data = frames.get(table)
        if data is not None:
            usable[table] = check_table(report, table, data)
            num_rows[table] = len(data) if isinstance(data, pd.DataFrame) else data.num_rows
    tracks, meta, rec = usable.get("tracks"), usable.get("tracksMeta"), usable.get("recordingMeta")
    if tracks is not None and meta is not None:
        _check_tracks_vs_meta(report, tracks, meta)
    if rec is None or not check_one_row(report, "recordingMeta", num_rows["recordingMeta"]):
        return
    _check_recording_row(report, rec, meta, num_rows.get("tracksMeta"))
    _check_frames_table(report, num_rows.get("frames"), rec)
    if tracks is not None:
        _check_tracks_vs_recording(report, tracks, rec)


def read_parquet(report: Report, folder: Path, table: str) -> pa.Table | None:
    """``folder/<table>.parquet``, or None with a ``missing-table`` or ``unreadable`` failure.

    Example:
        >>> r = Report(); read_parquet(r, Path("/nonexistent"), "tracks"), r.by_rule()
        (None, {'missing-table': 1})
    """
    path = folder / f"{table}.parquet"
    if not path.is_file():
        where = "does not exist" if not folder.is_dir() else "has no such file"
        report.add(Failure(table, None, None, "missing-table", f"{path} not found: the folder {where}"))
        return None
    try:
        return pq.read_table(path)
    except (pa.ArrowException, OSError, ValueError) as exc:
        report.add(Failure(table, None, None, "unreadable", f"{path} cannot be read as Parquet: {exc}"))
        return None


def check_recording(report: Report, folder: Path) -> dict[str, pa.Table | None]:
    """Validate a recording folder into ``report`` (:func:`validate_recording`), keeping the tables read.

    Args:
        report: Where the failures go, named by table.
        folder: The recording folder.

    Returns:
        Table name -> the Arrow table read (None: missing or unreadable), for checks on top.
    """
    frames = {table: read_parquet(report, folder, table) for table in TABLES}
    check_tables(report, frames)
    # Optional per-recording tables (frames.parquet) are checked when present.
    for table in EXTRA_TABLES:
        if (folder / f"{table}.parquet").is_file():
            data = read_parquet(report, folder, table)
            if data is not None:
                check_table(report, table, data)
    return frames


def validate_recording(folder: str | Path, *, max_rows: int = MAX_ROWS) -> Report:
    """Validate the tables of a recording folder and their consistency (the schema layer only).

    A missing or unreadable file is a failure, not an exception. This is
    what a build checks before it keeps a recording; ``dtdata validate``
    (:func:`dtdata.validation.engine.validate_path`) adds neighbours and
    physical plausibility.

    Args:
        folder: The recording folder.
        max_rows: Failing rows listed per (table, column, rule).

    Returns:
        A :class:`~dtdata.validation.report.Report`.

    Example:
        >>> validate_recording("/nonexistent").by_rule()
        {'missing-table': 3}
    """
    report = Report(max_rows)
    check_recording(report, Path(folder))
    return report


def validate_tables(frames: dict[str, pd.DataFrame | pa.Table | None], *, max_rows: int = MAX_ROWS) -> Report:
    """Validate a recording's tables held in memory, and their consistency.

    The same checks as :func:`validate_recording`, for tables that were read
    some other way (CSV, a database). A table that is None or absent is
    skipped, not reported: the caller reports why it is missing.

    Args:
        frames: Table name -> a DataFrame or Arrow table (or None).
        max_rows: Failing rows listed per (table, column, rule).

    Returns:
        A :class:`~dtdata.validation.report.Report`.

    Example:
        >>> validate_tables({"tracksMeta": pd.DataFrame({"trackId": [1]})}).by_rule()["missing-column"]
        22
    """
    report = Report(max_rows)
    check_tables(report, frames)
    return report


def is_recording(folder: Path) -> bool:
    """Whether a folder holds any of the recording tables as Parquet.

    Example:
        >>> is_recording(Path("/nonexistent"))
        False
    """
    return any((folder / f"{t}.parquet").is_file() for t in TABLES)


def validate_folder(path: str | Path, *, max_rows: int = MAX_ROWS) -> Report:
    """The schema layer of a recording folder, a dataset folder of recordings, or one table file.

    A dataset folder's immediate subfolders are recordings; their failures
    name tables as ``<subfolder>/<table>``. A ``<table>.parquet`` file is
    validated alone, without cross-checks.

    Args:
        path: The folder or file.
        max_rows: Failing rows listed per (table, column, rule) and recording.

    Returns:
        A :class:`~dtdata.validation.report.Report`; a ``missing-table``
        failure on table ``recording`` when the path holds no recording.

    Example:
        >>> validate_folder("/nonexistent").failures[0].table
        'recording'
    """
    path = Path(path)
    report = Report(max_rows)
    if path.is_file() and path.suffix == ".parquet" and path.stem in TABLES + EXTRA_TABLES:
        data = read_parquet(report, path.parent, path.stem)
        if data is not None:
            check_table(report, path.stem, data)
        return report
    if path.is_dir():
        if is_recording(path):
            return validate_recording(path, max_rows=max_rows)
        subs = sorted(p for p in path.iterdir() if p.is_dir() and is_recording(p))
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
