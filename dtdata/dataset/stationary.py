"""Standing vehicles: tracks whose smoothed position never leaves a small disc.

A track is *stationary* when it lasts at least ``STATIONARY_MIN_SECONDS``
and every one of its smoothed positions lies within a radius ``r`` of the
track's median position::

    max_i |p_i - median(p)| <= r        (median taken per coordinate)

A parked car, or a car broken down on the road, is stationary; a queued
car that stops and later drives off is not (it moves farther than ``r``),
nor is a track too short to tell (a vehicle seen for two frames). Such a
vehicle's speed is zero and its heading is noise, so the checks meant for
driving vehicles leave it alone (see docs/interactions.md).

Example:
    >>> import numpy as np
    >>> bool(is_stationary(np.array([0.0, 0.2, -0.1]), np.array([5.0, 5.1, 4.9]), duration_s=30.0))
    True
    >>> t = np.array([0.0, 2.0, 0.0, 2.0])
    >>> stationary_rows(np.array([1, 1, 2, 2]), t, np.array([0, 0.1, 0, 9.0]), np.zeros(4)).tolist()
    [True, True, False, False]
"""

from __future__ import annotations

import numpy as np
import pandas as pd

__all__ = ["STATIONARY_RADIUS_M", "STATIONARY_MIN_SECONDS", "is_stationary", "stationary_rows"]

STATIONARY_RADIUS_M = 1.0
"""Largest distance (m) of any smoothed position from the track's median
position for the vehicle to count as stationary. It stands well above the
noise left in smoothed positions (centimetres to a few decimetres) and
well below the distance a vehicle covers when it drives off (a car length
and more), so a standing vehicle's jitter does not make it move and a
queued vehicle that drives away does not stand."""

STATIONARY_MIN_SECONDS = 2.0
"""Shortest track (s, rows x frame interval) that can be stationary: the
length below which tracksMeta.flagShort calls a track short. Over 2 s a
vehicle that stays within 1 m of its median position moves slower than
1 m/s on average; over two frames even a fast one does."""


def is_stationary(
    x: np.ndarray,
    y: np.ndarray,
    duration_s: float,
    radius_m: float = STATIONARY_RADIUS_M,
    min_seconds: float = STATIONARY_MIN_SECONDS,
) -> bool:
    """Whether one track stands still: long enough, and every position within ``radius_m`` of the median.

    Args:
        x, y: The track's ground positions (m); NaN entries are ignored.
        duration_s: How long the track lasts (its rows times the frame interval).
        radius_m: The radius (m).
        min_seconds: The shortest track that can be stationary (s).

    Returns:
        True when the track lasts at least ``min_seconds``, has a position,
        and none lies farther than ``radius_m`` from the median position.
    """
    x, y = np.asarray(x, np.float64), np.asarray(y, np.float64)
    ok = np.isfinite(x) & np.isfinite(y)
    if not ok.any() or not duration_s >= min_seconds:
        return False
    x, y = x[ok], y[ok]
    return bool(np.hypot(x - np.median(x), y - np.median(y)).max() <= radius_m)


def stationary_rows(
    track_id: np.ndarray,
    time: np.ndarray,
    x: np.ndarray,
    y: np.ndarray,
    radius_m: float = STATIONARY_RADIUS_M,
    min_seconds: float = STATIONARY_MIN_SECONDS,
) -> np.ndarray:
    """Per row, whether its track is stationary (:func:`is_stationary`), for a table of many tracks.

    A track's duration is its time span plus its median time step (its rows
    times the frame interval when it has no gaps).

    Args:
        track_id: (N,) track id of each row.
        time: (N,) time of each row (s).
        x, y: (N,) ground positions (m); NaN entries are ignored.
        radius_m: The radius (m).
        min_seconds: The shortest track that can be stationary (s).

    Returns:
        (N,) bool.
    """
    x, y = np.asarray(x, np.float64), np.asarray(y, np.float64)
    frame = pd.DataFrame(
        {"t": np.asarray(track_id), "time": np.asarray(time, np.float64), "x": x, "y": y}
    )
    by = frame.groupby("t")
    med = by[["x", "y"]].transform("median")
    dist = pd.Series(np.hypot(x - med["x"].to_numpy(), y - med["y"].to_numpy()))
    far = (
        dist.where(np.isfinite(dist), -np.inf)
        .groupby(frame["t"].to_numpy())
        .transform("max")
        .to_numpy()
    )
    step = frame.sort_values(["t", "time"]).groupby("t")["time"].diff()
    span = (by["time"].transform("max") - by["time"].transform("min")).to_numpy()
    typical = step.groupby(frame["t"]).transform("median").reindex(frame.index).fillna(0.0)
    duration = span + typical.to_numpy()
    return (far <= radius_m) & np.isfinite(far) & (duration >= min_seconds)
