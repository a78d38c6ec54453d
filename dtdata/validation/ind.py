"""inD drops: ``NN_tracks.csv``, ``NN_tracksMeta.csv`` and ``NN_recordingMeta.csv`` of intersections.

Checks every column against inD's layout (frames and ids from 0, heading in
degrees), the files against each other (``trackLifetime`` too), the units
of the vehicle lengths and the physical plausibility of the motion;
pedestrians and bicycles are left out of the overlap check.

Example:
    >>> validate_ind(Path("/nonexistent")).by_rule()
    {'missing-table': 1}
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from dtdata.dataset import plausibility
from dtdata.validation.checks import check_one_row, check_unit, numbers, numbers_or_nan, scalar
from dtdata.validation.columns import (
    Spec,
    check_frames_past,
    check_stated,
    read_csv_recording,
)
from dtdata.validation.highd import inputs, validate_drop_recordings
from dtdata.validation.report import Report
from dtdata.validation.schema import MAX_ROWS

__all__ = ["IND", "inputs", "validate_ind"]

#: inD classes that are not vehicles: counted as VRUs, left out of the overlap check.
VRU_CLASSES = ("pedestrian", "bicycle")


IND: dict[str, list[Spec]] = {
    "tracks": [
        Spec("recordingId", "integer", minimum=0),
        Spec("trackId", "integer", minimum=0),
        Spec("frame", "integer", minimum=0),
        Spec("trackLifetime", "integer", minimum=0),
        Spec("xCenter", unit="m"),
        Spec("yCenter", unit="m"),
        Spec("heading", unit="deg", minimum=0, maximum=360),
        Spec("width", unit="m", minimum=0, nullable=True),
        Spec("length", unit="m", minimum=0, nullable=True),
        *(Spec(n, unit="m/s") for n in ("xVelocity", "yVelocity")),
        *(Spec(n, unit="m/s^2") for n in ("xAcceleration", "yAcceleration")),
        *(Spec(n, unit="m/s") for n in ("lonVelocity", "latVelocity")),
        *(Spec(n, unit="m/s^2") for n in ("lonAcceleration", "latAcceleration")),
    ],
    "tracksMeta": [
        Spec("recordingId", "integer", minimum=0),
        Spec("trackId", "integer", minimum=0),
        Spec("initialFrame", "integer", minimum=0),
        Spec("finalFrame", "integer", minimum=0),
        Spec("numFrames", "integer", minimum=1),
        Spec("width", unit="m", minimum=0, nullable=True),
        Spec("length", unit="m", minimum=0, nullable=True),
        Spec(
            "class",
            "string",
            allowed=("car", "van", "truck", "bus", "truck_bus", "trailer", "motorcycle", "bicycle", "pedestrian", "unknown"),
        ),
    ],
    "recordingMeta": [
        Spec("recordingId", "integer", minimum=0),
        Spec("locationId", "string", nullable=True),
        Spec("frameRate", unit="Hz", minimum=0, exclusive_minimum=True),
        Spec("speedLimit", unit="m/s", minimum=0, sentinels=(-1,)),
        Spec("weekday", "string", nullable=True),
        Spec("startTime", "integer", minimum=0, maximum=23, sentinels=(-1,)),
        Spec("duration", unit="s", minimum=0),
        Spec("numTracks", "integer", minimum=0),
        Spec("numVehicles", "integer", minimum=0),
        Spec("numVRUs", "integer", minimum=0),
        Spec("latLocation", unit="deg", minimum=-90, maximum=90),
        Spec("lonLocation", unit="deg", minimum=-180, maximum=180),
        Spec("xUtmOrigin", unit="m"),
        Spec("yUtmOrigin", unit="m"),
        Spec("orthoPxToMeter", unit="m/px", minimum=0, nullable=True),
    ],
}


def validate_ind(path: Path, *, max_rows: int = MAX_ROWS) -> Report:
    """Validate an inD drop: exactly the recordings ``path`` names (:func:`dtdata.validation.highd.drop_recordings`).

    Args:
        path: One recording's file (``NN_tracks.csv`` ...: that recording), the
            folder with the ``NN_`` files (all of them), or a folder above it.
        max_rows: Failing rows listed per (file, column, rule); the rest are counted.

    Returns:
        A :class:`~dtdata.validation.report.Report` whose tables are file names (``01_tracks.csv``).

    Example:
        >>> validate_ind(Path("/nonexistent")).by_rule()
        {'missing-table': 1}
    """
    return validate_drop_recordings(path, _ind_recording, max_rows)


def _ind_recording(report: Report, folder: Path, prefix: str) -> None:
    labels, tr, tm, rm = read_csv_recording(
        report, folder, prefix, IND, tid="trackId", sizes=(("width", "width"), ("length", "length")),
        lifetime="trackLifetime",
    )
    L = labels["tracks"]
    if tm is not None and "class" in tm:
        vehicle = ~tm["class"].isin(VRU_CLASSES).to_numpy()
        check_unit(report, labels["tracksMeta"], "length", numbers_or_nan(tm, "length")[vehicle], "m")
    fps = None
    if check_one_row(report, labels["recordingMeta"], None if rm is None else len(rm)):
        fps = scalar(rm, "frameRate")
        duration = scalar(rm, "duration")
        last = round(duration * fps) - 1 if fps and duration is not None else None
        check_frames_past(report, L, numbers(tr, "frame"), last, "duration x frameRate - 1")
        if tm is not None:
            R = labels["recordingMeta"]
            vru = int(tm["class"].isin(VRU_CLASSES).sum()) if "class" in tm else 0
            check_stated(report, R, "numTracks", scalar(rm, "numTracks"), len(tm), f"rows of {labels['tracksMeta']}")
            check_stated(report, R, "numVRUs", scalar(rm, "numVRUs"), vru, "pedestrian and bicycle tracks")
            check_stated(report, R, "numVehicles", scalar(rm, "numVehicles"), len(tm) - vru, "other tracks")
    if tr is not None and fps:
        c = pd.DataFrame(
            {
                "row": np.arange(len(tr)),
                "trackId": numbers_or_nan(tr, "trackId"),
                "frame": numbers_or_nan(tr, "frame"),
                "time": numbers_or_nan(tr, "frame") / fps,
                "x": numbers_or_nan(tr, "xCenter"),
                "y": numbers_or_nan(tr, "yCenter"),
                "speed": np.hypot(numbers_or_nan(tr, "xVelocity"), numbers_or_nan(tr, "yVelocity")),
                "ax": numbers_or_nan(tr, "xAcceleration"),
                "ay": numbers_or_nan(tr, "yAcceleration"),
                "length": numbers_or_nan(tr, "length"),
                "width": numbers_or_nan(tr, "width"),
                "heading": np.radians(numbers_or_nan(tr, "heading")),
            }
        )
        c = c[np.isfinite(c.trackId) & np.isfinite(c.time) & np.isfinite(c.x) & np.isfinite(c.y)]
        plausibility.check_motion(report, L, c, speed_column="xVelocity", acceleration_column="xAcceleration")
        vehicles = c
        if tm is not None and "class" in tm:
            vru_ids = set(numbers_or_nan(tm, "trackId")[tm["class"].isin(VRU_CLASSES).to_numpy()].tolist())
            vehicles = c[~c.trackId.isin(vru_ids)]
        plausibility.check_overlaps(report, L, vehicles, "xCenter")
