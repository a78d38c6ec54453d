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

from dtdata.kinematics import Kinematics

__all__ = ["TrackInput", "tracks_table", "tracks_meta_table", "classify_size"]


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
    """

    track_id: int
    kin: Kinematics
    boxes_frame: np.ndarray
    anchor_ref: np.ndarray
    length: float
    width: float


def classify_size(length: float, width: float) -> str:
    """Vehicle class from its size on the ground (metres).

    A rough rule for the built-in detector, which sees no appearance:
    motorcycle under 3 m long and 1.3 m wide, car up to 5.4 m, van up to
    7.5 m, longer vehicles are trucks (buses are not told apart from trucks).
    """
    if not np.isfinite(length):
        return "unknown"
    if length < 3.0 and (not np.isfinite(width) or width < 1.3):
        return "motorcycle"
    if length < 5.4:
        return "car"
    if length < 7.5:
        return "van"
    return "truck"


def tracks_table(tracks: list[TrackInput], fps: float) -> pd.DataFrame:
    """One row per track and frame, ordered by trackId then frame."""
    parts = []
    for t in tracks:
        k = t.kin
        b = t.boxes_frame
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
                    "bboxLeft": b[:, 0],
                    "bboxTop": b[:, 1],
                    "bboxWidth": b[:, 2] - b[:, 0],
                    "bboxHeight": b[:, 3] - b[:, 1],
                    "uRef": t.anchor_ref[:, 0],
                    "vRef": t.anchor_ref[:, 1],
                    "interpolated": k.interpolated,
                }
            )
        )
    if not parts:
        return _empty_tracks()
    return pd.concat(parts, ignore_index=True)


def _empty_tracks() -> pd.DataFrame:
    cols = {
        "frame": np.int32, "time": float, "trackId": np.int32, "xCenter": float, "yCenter": float,
        "xVelocity": float, "yVelocity": float, "xAcceleration": float, "yAcceleration": float,
        "speed": float, "heading": float, "bboxLeft": float, "bboxTop": float, "bboxWidth": float,
        "bboxHeight": float, "uRef": float, "vRef": float, "interpolated": bool,
    }  # fmt: skip
    return pd.DataFrame({c: pd.Series(dtype=d) for c, d in cols.items()})


def tracks_meta_table(tracks: list[TrackInput]) -> pd.DataFrame:
    """One row per track: extent in time, class, size and speed summary."""
    rows = []
    for t in tracks:
        k = t.kin
        speed = k.speed
        step = np.hypot(np.diff(k.x), np.diff(k.y))
        rows.append(
            {
                "trackId": t.track_id,
                "initialFrame": int(k.frames[0]),
                "finalFrame": int(k.frames[-1]),
                "numFrames": len(k.frames),
                "class": classify_size(t.length, t.width),
                "length": t.length if np.isfinite(t.length) else None,
                "width": t.width if np.isfinite(t.width) else None,
                "traveledDistance": float(step.sum()),
                "minSpeed": float(speed.min()),
                "maxSpeed": float(speed.max()),
                "meanSpeed": float(speed.mean()),
                "numDetections": int((~k.interpolated).sum()),
            }
        )
    cols = [
        "trackId", "initialFrame", "finalFrame", "numFrames", "class", "length", "width",
        "traveledDistance", "minSpeed", "maxSpeed", "meanSpeed", "numDetections",
    ]  # fmt: skip
    return pd.DataFrame(rows, columns=cols)
