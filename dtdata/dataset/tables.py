"""Assemble the per-recording tables: tracks, tracksMeta, recordingMeta.

Column names, units and order come from ``schemas/``; this module only
computes values. Missing values are NaN/None here and become nulls when the
tables are cast to their Arrow schema.

Example:
    >>> rows = track_rows(track_id=1, kin=kinematics, ...)  # doctest: +SKIP
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from dtdata.dataset.kinematics import Kinematics
from dtdata.dataset.stationary import STATIONARY_RADIUS_M, is_stationary
from dtdata.vehicles import classify_size

__all__ = ["TrackInput", "tracks_table", "tracks_meta_table", "NEIGHBOUR_COLUMNS"]

NEIGHBOUR_COLUMNS = (
    "precedingId",
    "followingId",
    "leftPrecedingId",
    "leftAlongsideId",
    "leftFollowingId",
    "rightPrecedingId",
    "rightAlongsideId",
    "rightFollowingId",
)


@dataclass(frozen=True)
class TrackInput:
    """What the tables need about one track.

    Attributes:
        track_id: Final track id (1-based).
        kin: Smoothed kinematics, frames relative to the recording start.
        boxes_frame: (N, 4) boxes in the frames' own pixels, NaN where the
            row was interpolated; N = len(kin.frames).
        anchor_ref: (N, 2) ground anchor in reference pixels.
        length, width: Estimated vehicle size in metres (NaN if unknown).
        at_border: (N,) True where the box touches the frame border.
        degraded: (N,) True where the frame's registration was not trusted.
        id_switch: The track shows signs of an identity switch.
        class_unstable: The class estimate changes along the track.
        vehicle_class: The class from the footprint fit; None to class by
            ``length`` and ``width`` (:func:`classify_size`).
    """

    track_id: int
    kin: Kinematics
    boxes_frame: np.ndarray
    anchor_ref: np.ndarray
    length: float
    width: float
    at_border: np.ndarray
    degraded: np.ndarray
    id_switch: bool = False
    class_unstable: bool = False
    vehicle_class: str | None = None




#: Row-level plausibility limits (road vehicles): |acceleration| in m/s², |jerk| in m/s³.
MAX_ACCELERATION = 9.0
MAX_JERK = 15.0
#: Track-level limits: shortest track (s) and plausible mean speed range (km/h).
MIN_TRACK_SECONDS = 2.0
SPEED_RANGE_KMH = (10.0, 200.0)


def implausible_motion(kin: Kinematics, fps: float) -> np.ndarray:
    """Rows whose acceleration or jerk exceeds what a road vehicle can do."""
    acc = np.hypot(kin.ax, kin.ay)
    if len(acc) > 1:
        jerk = np.hypot(np.gradient(kin.ax), np.gradient(kin.ay)) * fps
    else:
        jerk = np.zeros_like(acc)
    return (acc > MAX_ACCELERATION) | (jerk > MAX_JERK)


def tracks_table(tracks: list[TrackInput], fps: float) -> pd.DataFrame:
    """One row per track and frame, ordered by trackId then frame.

    Columns that a later stage fills (lanes, neighbours, geo-reference) are
    null here.
    """
    parts = []
    for t in tracks:
        k = t.kin
        b = t.boxes_frame
        n = len(k.frames)
        null_f = np.full(n, np.nan)
        null_i = pd.array([None] * n, dtype="Int32")
        parts.append(
            pd.DataFrame(
                {
                    "frame": k.frames.astype(np.int32),
                    "time": k.frames / fps,
                    "trackId": np.full(len(k.frames), t.track_id, dtype=np.int32),
                    "xCenter": k.x,
                    "yCenter": k.y,
                    "xVelocity": k.vx,
                    "yVelocity": k.vy,
                    "xAcceleration": k.ax,
                    "yAcceleration": k.ay,
                    "speed": k.speed,
                    "heading": k.heading,
                    "lonVelocity": null_f,
                    "latVelocity": null_f,
                    "lonAcceleration": null_f,
                    "latAcceleration": null_f,
                    "latitude": null_f,
                    "longitude": null_f,
                    "positionStd": null_f,
                    "bboxLeft": b[:, 0],
                    "bboxTop": b[:, 1],
                    "bboxWidth": b[:, 2] - b[:, 0],
                    "bboxHeight": b[:, 3] - b[:, 1],
                    "uRef": t.anchor_ref[:, 0],
                    "vRef": t.anchor_ref[:, 1],
                    "interpolated": k.interpolated,
                    "laneId": null_i,
                    "distanceAlong": null_f,
                    "laneOffset": null_f,
                    **{c: null_i for c in NEIGHBOUR_COLUMNS},
                    "dhw": null_f,
                    "thw": null_f,
                    "ttc": null_f,
                    "atBorder": t.at_border,
                    "registrationDegraded": t.degraded,
                    "implausibleMotion": implausible_motion(k, fps),
                }
            )
        )
    if not parts:
        return _empty_tracks()
    return pd.concat(parts, ignore_index=True)


def _empty_tracks() -> pd.DataFrame:
    from dtdata.validation.schema import arrow_schema

    return arrow_schema("tracks").empty_table().to_pandas()


def tracks_meta_table(
    tracks: list[TrackInput], fps: float, stationary_radius_m: float = STATIONARY_RADIUS_M
) -> pd.DataFrame:
    """One row per track: extent in time, class, size, speed summary and flags.

    A track is ``stationary`` when it lasts at least 2 s and no smoothed
    position lies farther than ``stationary_radius_m`` from its median
    position (:func:`dtdata.dataset.stationary.is_stationary`); a stationary
    vehicle's zero speed does not raise ``flagSpeedOutOfRange``.
    """
    rows = []
    for t in tracks:
        k = t.kin
        speed = k.speed
        step = np.hypot(np.diff(k.x), np.diff(k.y))
        standing = is_stationary(k.x, k.y, len(k.frames) / fps, stationary_radius_m)
        rows.append(
            {
                "trackId": t.track_id,
                "initialFrame": int(k.frames[0]),
                "finalFrame": int(k.frames[-1]),
                "numFrames": len(k.frames),
                "class": t.vehicle_class or classify_size(t.length, t.width),
                "length": t.length if np.isfinite(t.length) else None,
                "width": t.width if np.isfinite(t.width) else None,
                "traveledDistance": float(step.sum()),
                "minSpeed": float(speed.min()),
                "maxSpeed": float(speed.max()),
                "meanSpeed": float(speed.mean()),
                "numDetections": int((~k.interpolated).sum()),
                "drivingDirection": _driving_direction(k),
                "stationary": standing,
                "numLaneChanges": None,
                "minDHW": None,
                "minTHW": None,
                "minTTC": None,
                "meanPositionStd": None,
                "flagShort": len(k.frames) / fps < MIN_TRACK_SECONDS,
                "flagSpeedOutOfRange": not standing
                and not (SPEED_RANGE_KMH[0] <= float(speed.mean()) * 3.6 <= SPEED_RANGE_KMH[1]),
                "flagClassUnstable": t.class_unstable,
                "flagIdSwitch": t.id_switch,
                "flagOverlap": False,
            }
        )
    from dtdata.validation.schema import arrow_schema

    cols = arrow_schema("tracksMeta").names
    return pd.DataFrame(rows, columns=cols)


def _driving_direction(k: Kinematics) -> int | None:
    """highD convention: 1 towards -x, 2 towards +x; None when it barely moves along x."""
    dx = float(k.x[-1] - k.x[0])
    if abs(dx) < 1.0:
        return None
    return 2 if dx > 0 else 1
