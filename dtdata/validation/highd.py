"""highD drops: ``NN_tracks.csv``, ``NN_tracksMeta.csv`` and ``NN_recordingMeta.csv``.

Checks every column against highD's layout (frames and ids from 1, 0 for
"no neighbour", -1 for "no minimum"), the files against each other, the
lanes against ``upperLaneMarkings``/``lowerLaneMarkings``, the neighbours
and the physical plausibility of the motion (:mod:`dtdata.dataset.plausibility`).

Example:
    >>> validate_highd(Path("/nonexistent")).by_rule()
    {'missing-table': 1}
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd

from dtdata.dataset import plausibility
from dtdata.dataset.stationary import stationary_rows
from dtdata.validation.checks import (
    NEIGHBOUR_COLUMNS,
    check_one_row,
    check_unit,
    first_row_per_track,
    neighbour_frame,
    numbers,
    numbers_or_nan,
    scalar,
)
from dtdata.validation.columns import (
    RECORDING_FILES,
    Spec,
    check_frames_past,
    check_stated,
    read_csv_recording,
)
from dtdata.validation.report import Failure, Report
from dtdata.validation.schema import MAX_ROWS

__all__ = ["HIGHD", "LANE_MARGIN", "drop_recordings", "inputs", "missing_drop", "validate_drop_recordings", "validate_highd"]


def _ids(*names: str) -> list[Spec]:
    return [Spec(n, "integer", minimum=0, sentinels=(0,)) for n in names]


_DAYS = ("Mon", "Tue", "Wed", "Thu", "Fri", "Sat", "Sun")

HIGHD: dict[str, list[Spec]] = {
    "tracks": [
        Spec("frame", "integer", minimum=1),
        Spec("id", "integer", minimum=1),
        Spec("x", unit="m"),
        Spec("y", unit="m"),
        Spec("width", unit="m", minimum=0),
        Spec("height", unit="m", minimum=0),
        Spec("xVelocity", unit="m/s", minimum=-100, maximum=100),
        Spec("yVelocity", unit="m/s", minimum=-100, maximum=100),
        Spec("xAcceleration", unit="m/s^2"),
        Spec("yAcceleration", unit="m/s^2"),
        Spec("frontSightDistance", unit="m", minimum=0),
        Spec("backSightDistance", unit="m", minimum=0),
        Spec("dhw", unit="m", minimum=0, sentinels=(0,)),
        Spec("thw", unit="s", minimum=0, sentinels=(0,)),
        Spec("ttc", unit="s", sentinels=(0,)),
        Spec("precedingXVelocity", unit="m/s", sentinels=(0,)),
        *_ids(*NEIGHBOUR_COLUMNS.values()),
        Spec("laneId", "integer", minimum=0, sentinels=(0,)),
    ],
    "tracksMeta": [
        Spec("id", "integer", minimum=1),
        Spec("width", unit="m", minimum=0),
        Spec("height", unit="m", minimum=0),
        Spec("initialFrame", "integer", minimum=1),
        Spec("finalFrame", "integer", minimum=1),
        Spec("numFrames", "integer", minimum=1),
        Spec("class", "string", allowed=("Car", "Truck", "Van", "Bus", "Motorcycle", "Bicycle", "Person", "Unknown")),
        Spec("drivingDirection", "integer", allowed=(1, 2)),
        Spec("traveledDistance", unit="m", minimum=0),
        Spec("minXVelocity", unit="m/s", minimum=0),
        Spec("maxXVelocity", unit="m/s", minimum=0),
        Spec("meanXVelocity", unit="m/s", minimum=0),
        Spec("minDHW", unit="m", minimum=0, sentinels=(-1,)),
        Spec("minTHW", unit="s", minimum=0, sentinels=(-1,)),
        Spec("minTTC", unit="s", sentinels=(-1,)),
        Spec("numLaneChanges", "integer", minimum=0),
    ],
    "recordingMeta": [
        Spec("id", "integer", minimum=1),
        Spec("frameRate", unit="Hz", minimum=0, exclusive_minimum=True),
        Spec("locationId", "string", nullable=True),
        Spec("speedLimit", unit="m/s", minimum=0, sentinels=(-1,)),
        Spec("month", "string", nullable=True),
        Spec("weekDay", "string", allowed=_DAYS, nullable=True),
        Spec("startTime", "string", nullable=True),
        Spec("duration", unit="s", minimum=0),
        Spec("totalDrivenDistance", unit="m", minimum=0),
        Spec("totalDrivenTime", unit="s", minimum=0),
        Spec("numVehicles", "integer", minimum=0),
        Spec("numCars", "integer", minimum=0),
        Spec("numTrucks", "integer", minimum=0),
        Spec("upperLaneMarkings", "string", nullable=True),
        Spec("lowerLaneMarkings", "string", nullable=True),
    ],
}

def _prefixes(folder: Path) -> list[str]:
    names = {p.name for p in folder.glob("*_*.csv")}
    return sorted({n.split("_", 1)[0] for n in names if n.split("_", 1)[1] in RECORDING_FILES})


def drop_recordings(path: Path) -> list[tuple[Path, str]]:
    """The ``(folder, prefix)`` of each highD-style (highD, inD) recording that ``path`` names, and no other.

    A file ``NN_tracks.csv`` (or ``NN_tracksMeta.csv``, ``NN_recordingMeta.csv``)
    names its recording ``NN`` only. A folder names every recording in it;
    one that holds none names every recording in the folders below it (the
    ``data/`` folder of a highD release). Anything else names none.

    Example:
        >>> drop_recordings(Path("/nonexistent"))
        []
    """
    if path.is_file():
        prefix, _, rest = path.name.partition("_")
        return [(path.parent, prefix)] if prefix and rest in RECORDING_FILES else []
    if not path.is_dir():
        return []
    here = _prefixes(path)
    if here:
        return [(path, p) for p in here]
    folders = sorted({p.parent for p in path.rglob("*_*.csv")})
    return [(f, p) for f in folders for p in _prefixes(f)]


def inputs(path: Path) -> list[Path]:
    """The files a highD or inD validation of ``path`` reads (:func:`drop_recordings`).

    Example:
        >>> inputs(Path("/nonexistent"))
        []
    """
    files = [folder / f"{prefix}_{name}" for folder, prefix in drop_recordings(path) for name in RECORDING_FILES]
    return [f for f in files if f.is_file()]


def missing_drop(path: Path) -> Failure:
    """The failure for a path that names no highD-style recording."""
    expected = "NN_tracks.csv, NN_tracksMeta.csv or NN_recordingMeta.csv"
    if path.is_file():
        message = f"{path}: not a recording file of the drop; expected {expected}, or the folder holding them"
    else:
        message = f"{path}: no {expected} files found"
    return Failure("recording", None, None, "missing-table", message)


def validate_highd(path: Path, *, max_rows: int = MAX_ROWS) -> Report:
    """Validate a highD drop: exactly the recordings ``path`` names (:func:`drop_recordings`).

    Args:
        path: One recording's file (``NN_tracks.csv`` ...: that recording), the
            folder with the ``NN_`` files (all of them), or a folder above it.
        max_rows: Failing rows listed per (file, column, rule); the rest are counted.

    Returns:
        A :class:`~dtdata.validation.report.Report` whose tables are file names
        (``01_tracks.csv``; ``a/01_tracks.csv`` where recordings lie in several folders below ``path``).

    Example:
        >>> validate_highd(Path("/nonexistent")).by_rule()
        {'missing-table': 1}
    """
    return validate_drop_recordings(path, _highd_recording, max_rows)


def validate_drop_recordings(path: Path, check: Callable[[Report, Path, str], None], max_rows: int) -> Report:
    """Run ``check(report, folder, prefix)`` on each recording ``path`` names.

    Failures name files (``01_tracks.csv``); where the recordings lie in
    several folders below ``path``, with the folder (``a/01_tracks.csv``).
    """
    report = Report(max_rows)
    found = drop_recordings(path)
    if not found:
        report.add(missing_drop(path))
        return report
    base = path.parent if path.is_file() else path
    one_folder = len({folder for folder, _ in found}) == 1
    for folder, prefix in found:
        if one_folder:  # file names alone, as in every report of a drop; `checked` names the folder
            check(report, folder, prefix)
        else:
            sub = Report(max_rows)
            check(sub, folder, prefix)
            report.extend(sub, prefix=folder.relative_to(base).as_posix())
    return report


def _highd_recording(report: Report, folder: Path, prefix: str) -> None:
    labels, tr, tm, rm = read_csv_recording(
        report, folder, prefix, HIGHD, tid="id", sizes=(("width", "width"), ("height", "height"))
    )
    L = labels["tracks"]
    if tr is not None and tm is not None:
        _highd_sentinels(report, labels, tr, tm)
    check_unit(report, labels["tracksMeta"], "width", numbers(tm, "width"), "m")
    fps = None
    if check_one_row(report, labels["recordingMeta"], None if rm is None else len(rm)):
        fps = scalar(rm, "frameRate")
        duration = scalar(rm, "duration")
        last = round(duration * fps) if fps and duration is not None else None
        check_frames_past(report, L, numbers(tr, "frame"), last, "duration x frameRate")
        check_frames_past(
            report, labels["tracksMeta"], numbers(tm, "finalFrame"), last, "duration x frameRate", "finalFrame"
        )
        if tm is not None:
            classes = tm["class"] if "class" in tm else pd.Series(dtype=object)
            R = labels["recordingMeta"]
            check_stated(report, R, "numVehicles", scalar(rm, "numVehicles"), len(tm), f"rows of {labels['tracksMeta']}")
            check_stated(report, R, "numCars", scalar(rm, "numCars"), int((classes == "Car").sum()), "Car tracks")
            check_stated(report, R, "numTrucks", scalar(rm, "numTrucks"), int((classes == "Truck").sum()), "Truck tracks")
    if tr is None:
        return
    if rm is not None and len(rm) == 1:
        _highd_lanes(report, labels, tr, rm)
    nb = neighbour_frame(tr, "id", "frame", NEIGHBOUR_COLUMNS, zero_is_none=True)
    plausibility.check_neighbours(report, L, nb, NEIGHBOUR_COLUMNS)
    if fps:
        w, h = numbers_or_nan(tr, "width"), numbers_or_nan(tr, "height")
        c = pd.DataFrame(
            {
                "row": np.arange(len(tr)),
                "trackId": numbers_or_nan(tr, "id"),
                "frame": numbers_or_nan(tr, "frame"),
                "time": numbers_or_nan(tr, "frame") / fps,
                "x": numbers_or_nan(tr, "x") + w / 2,
                "y": numbers_or_nan(tr, "y") + h / 2,
                "length": w,
                "width": h,
            }
        )
        vx, vy = numbers_or_nan(tr, "xVelocity"), numbers_or_nan(tr, "yVelocity")
        if vx is not None and vy is not None:
            c["speed"] = np.hypot(vx, vy)
        ax, ay = numbers_or_nan(tr, "xAcceleration"), numbers_or_nan(tr, "yAcceleration")
        if ax is not None:
            c["ax"], c["ay"] = ax, ay if ay is not None else 0.0
        c = c[np.isfinite(c.trackId) & np.isfinite(c.time) & np.isfinite(c.x) & np.isfinite(c.y)]
        plausibility.check_motion(report, L, c, speed_column="xVelocity", acceleration_column="xAcceleration")
        plausibility.check_overlaps(report, L, c, "x")


#: Rows whose centre is this close to a marking (m) are not checked against their laneId.
LANE_MARGIN = 0.05


def _markings(report: Report, label: str, rm: pd.DataFrame, column: str) -> list[float] | None:
    """Marking y positions from a ``a;b;c`` cell; None when absent or empty, a failure when malformed."""
    if column not in rm:
        return None
    text = rm[column].iloc[0]
    if not isinstance(text, str) or not text.strip():
        return None
    try:
        values = [float(v) for v in text.split(";")]
    except ValueError:
        report.add(
            Failure(label, column, 0, "type", f"{column} = {text!r}; expected y positions separated by ';' (m)")
        )
        return None
    if any(b <= a for a, b in zip(values, values[1:], strict=False)):
        report.add(Failure(label, column, 0, "type", f"{column} = {text!r}; expected increasing y positions"))
        return None
    return values


def _highd_lanes(report: Report, labels: dict[str, str], tr: pd.DataFrame, rm: pd.DataFrame) -> None:
    """laneId against the lane markings: highD numbers the lanes between consecutive
    upper markings 2, 3, ... and those between lower markings on from there."""
    R, L = labels["recordingMeta"], labels["tracks"]
    upper = _markings(report, R, rm, "upperLaneMarkings")
    lower = _markings(report, R, rm, "lowerLaneMarkings")
    y, h, lane = numbers(tr, "y"), numbers(tr, "height"), numbers(tr, "laneId")
    if upper is None or lower is None or y is None or h is None:
        return
    yc = y + h / 2
    expected = np.full(len(tr), np.nan)
    near = np.zeros(len(tr), dtype=bool)
    for marks, first_id in ((upper, 2), (lower, len(upper) + 2)):
        m = np.asarray(marks)
        k = np.searchsorted(m, yc, side="right")  # marks[k-1] <= yc < marks[k]
        inside = (k >= 1) & (k < len(m))
        expected = np.where(inside, first_id + k - 1, expected)
        near |= np.min(np.abs(yc[:, None] - m[None, :]), axis=1) < LANE_MARGIN
    ids = numbers(tr, "id")
    x, w, frame, fps = numbers(tr, "x"), numbers(tr, "width"), numbers(tr, "frame"), scalar(rm, "frameRate")
    # A vehicle standing still outside the lanes (parked on the shoulder) does not say the lanes miss the road.
    standing = np.zeros(len(tr), bool)
    if ids is not None and x is not None and w is not None and frame is not None and fps:
        standing = stationary_rows(ids, frame / fps, x + w / 2, yc)
    off = np.isfinite(yc) & np.isnan(expected) & ~near & ~standing
    first_off = first_row_per_track(np.flatnonzero(off), ids)
    report.add_rows(
        L, "y", "lane-coverage", first_off,
        lambda i: f"track {ids[first_off[i]]:g}: centre y = {yc[first_off[i]]:.2f} m (line {first_off[i] + 2}) "
        f"is outside every lane of {R} (upper {upper}, lower {lower})",
    )  # fmt: skip
    if lane is None:
        return
    bad = np.flatnonzero(np.isfinite(expected) & np.isfinite(lane) & (lane != expected) & ~near)
    report.add_rows(
        L, "laneId", "lane-mismatch", bad,
        lambda i: f"laneId = {lane[bad[i]]:g} (line {bad[i] + 2}) but the centre y = {yc[bad[i]]:.2f} m lies in "
        f"lane {expected[bad[i]]:g} of the markings",
    )  # fmt: skip


def _highd_sentinels(report: Report, labels: dict[str, str], tr: pd.DataFrame, tm: pd.DataFrame) -> None:
    """dhw without a preceding vehicle, and a -1 minimum for a track that has a preceding vehicle."""
    pre, dhw = numbers(tr, "precedingId"), numbers(tr, "dhw")
    L = labels["tracks"]
    if pre is not None and dhw is not None:
        rows = np.flatnonzero((pre == 0) & np.isfinite(dhw) & (dhw != 0))
        report.add_rows(
            L, "dhw", "sentinel", rows,
            lambda i: f"dhw = {dhw[rows[i]]:g} m (line {rows[i] + 2}) but precedingId = 0 (none); expected dhw 0",
        )  # fmt: skip
        ids = numbers(tr, "id")
        with_pre = set(ids[(pre > 0) & (dhw > 0)].tolist()) if ids is not None else set()
        mid, min_dhw = numbers(tm, "id"), numbers(tm, "minDHW")
        if mid is not None and min_dhw is not None:
            rows2 = np.flatnonzero((min_dhw == -1) & np.isin(mid, list(with_pre)))
            report.add_rows(
                labels["tracksMeta"], "minDHW", "sentinel", rows2,
                lambda i: f"track {mid[rows2[i]]:g}: minDHW = -1 (none) but the track has rows with a preceding vehicle",
            )  # fmt: skip


