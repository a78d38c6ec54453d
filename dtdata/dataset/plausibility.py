"""Physical plausibility and neighbour consistency of trajectories, whatever their format.

The checks work on a *canonical* frame that every format's validator builds
from its own columns (SI units, any right-handed or image-like metric frame):

========== ======== ===============================================
column     unit     meaning
========== ======== ===============================================
row        -        0-based row in the file or table reported
trackId    -        vehicle id
frame      -        frame number (for per-frame comparisons)
time       s        time of the row
x, y       m        footprint centre
speed      m/s      stated speed (NaN: not checked)
ax, ay     m/s²     stated acceleration (NaN: not checked)
length     m        footprint length along the heading (NaN: unknown)
width      m        footprint width (NaN: unknown)
heading    rad      footprint direction (NaN: 0, axis-aligned)
stationary -        optional: the track stands still (else from x, y)
========== ======== ===============================================

A stationary track (:mod:`dtdata.dataset.stationary`: at least 2 s long,
no position farther than 1 m from its median) has a zero speed and a heading that is noise, so
the checks meant for driving vehicles leave it alone: no ``speed-mismatch``
(its speed is noise against a zero median), and in ``overlap`` a pair with
a stationary vehicle is tested with heading-free footprints.

Example:
    >>> import pandas as pd
    >>> from dtdata.validation.engine import Report
    >>> c = pd.DataFrame({"row": [0, 1, 2], "trackId": 1, "frame": [0, 1, 2], "time": [0, .1, .2],
    ...                   "x": [0, 1, 2.0], "y": 0.0, "speed": 10.0})
    >>> r = Report(); check_motion(r, "t.csv", c, speed_column="v"); r.ok
    True
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from dtdata.dataset.stationary import stationary_rows
from dtdata.validation.engine import Report

__all__ = [
    "check_motion",
    "check_overlaps",
    "check_neighbours",
    "MAX_ACCELERATION",
    "MAX_JERK",
    "SPEED_TOLERANCE",
]

#: Largest plausible acceleration magnitude of a road vehicle, m/s².
MAX_ACCELERATION = 9.0
#: Largest plausible jerk magnitude, m/s³.
MAX_JERK = 15.0
#: A track's speed disagrees with its positions when the median difference
#: exceeds this many m/s and this fraction of its median speed.
SPEED_TOLERANCE = (1.0, 0.10)
#: Footprints are shrunk by this margin (m, each side) before testing overlap.
OVERLAP_MARGIN = 0.05
_MIN_STEPS = 4


def _id(value: object) -> str:
    """An id for messages: 3.0 -> '3'."""
    try:
        f = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return str(value)
    return str(int(f)) if f.is_integer() else str(f)


def _stationary(c: pd.DataFrame) -> np.ndarray:
    """Per row of a canonical frame, whether its track stands still (its ``stationary`` column, else from x, y)."""
    if "stationary" in c:
        return c["stationary"].eq(True).to_numpy(bool)
    if not {"trackId", "time", "x", "y"} <= set(c.columns):
        return np.zeros(len(c), dtype=bool)
    return stationary_rows(*(c[k].to_numpy(float) for k in ("trackId", "time", "x", "y")))


def check_motion(
    report: Report,
    table: str,
    c: pd.DataFrame,
    *,
    speed_column: str | None = None,
    acceleration_column: str | None = None,
) -> None:
    """Speed against the derivative of position; acceleration and jerk bounds.

    Adds ``speed-mismatch`` (one per track, at its first row; not for a
    stationary track, whose speed is noise about zero),
    ``implausible-acceleration`` and ``implausible-jerk`` (per row).
    """
    c = c.sort_values(["trackId", "time"], kind="stable")
    still = _stationary(c)
    tid = c["trackId"].to_numpy()
    same = np.r_[False, tid[1:] == tid[:-1]]
    t = c["time"].to_numpy(float)
    dt = np.r_[np.nan, np.diff(t)]
    step = same & (dt > 0)
    rows = c["row"].to_numpy()
    if speed_column is not None and "speed" in c:
        x, y, s = (c[k].to_numpy(float) for k in ("x", "y", "speed"))
        with np.errstate(invalid="ignore", divide="ignore"):
            derived = np.hypot(np.r_[np.nan, np.diff(x)], np.r_[np.nan, np.diff(y)]) / dt
        stated = (s + np.r_[np.nan, s[:-1]]) / 2
        ok = step & np.isfinite(derived) & np.isfinite(stated) & ~still
        frame = pd.DataFrame({"tid": tid[ok], "diff": np.abs(derived - stated)[ok], "s": stated[ok]})
        stats = frame.groupby("tid").agg(diff=("diff", "median"), s=("s", "median"), n=("diff", "size"))
        abs_tol, rel_tol = SPEED_TOLERANCE
        bad = stats[(stats.n >= _MIN_STEPS) & (stats["diff"] > abs_tol) & (stats["diff"] > rel_tol * stats.s)]
        first = pd.Series(rows, index=tid).groupby(level=0).min()
        b_id, b_diff, b_s = bad.index.to_numpy(), bad["diff"].to_numpy(), bad.s.to_numpy()
        report.add_rows(
            table,
            speed_column,
            "speed-mismatch",
            first.reindex(b_id).to_numpy(),
            lambda i: (
                f"track {_id(b_id[i])}: stated speed differs from the derivative of its positions by "
                f"{b_diff[i]:.2f} m/s (median; median stated speed {b_s[i]:.2f} m/s): check units, "
                "columns and frame rate"
            ),
        )
    if acceleration_column is not None and "ax" in c:
        ax = c["ax"].to_numpy(float)
        ay = c["ay"].to_numpy(float) if "ay" in c else np.zeros(len(c))
        mag = np.hypot(ax, np.nan_to_num(ay))
        hit = np.flatnonzero(np.isfinite(mag) & (mag > MAX_ACCELERATION))
        report.add_rows(
            table,
            acceleration_column,
            "implausible-acceleration",
            rows[hit],
            lambda i: f"track {_id(tid[hit[i]])}: acceleration {mag[hit[i]]:.2f} m/s^2 exceeds {MAX_ACCELERATION:g}",
        )
        with np.errstate(invalid="ignore", divide="ignore"):
            jerk = np.hypot(np.r_[np.nan, np.diff(ax)], np.r_[np.nan, np.diff(np.nan_to_num(ay))]) / dt
        hit2 = np.flatnonzero(step & np.isfinite(jerk) & (jerk > MAX_JERK))
        report.add_rows(
            table,
            acceleration_column,
            "implausible-jerk",
            rows[hit2],
            lambda i: f"track {_id(tid[hit2[i]])}: jerk {jerk[hit2[i]]:.1f} m/s^3 exceeds {MAX_JERK:g}",
        )


def _overlapping(
    p: np.ndarray, half: np.ndarray, h: np.ndarray, i: np.ndarray, j: np.ndarray
) -> np.ndarray:
    """Which rectangle pairs (i[k], j[k]) overlap (separating axis test), vectorised."""
    u = np.stack([np.cos(h), np.sin(h)], 1)
    v = np.stack([-np.sin(h), np.cos(h)], 1)
    d = p[j] - p[i]
    overlap = np.ones(i.size, dtype=bool)
    for axis in (u[i], v[i], u[j], v[j]):

        def radius(k: np.ndarray, a: np.ndarray = axis) -> np.ndarray:
            return half[k, 0] * np.abs((u[k] * a).sum(1)) + half[k, 1] * np.abs((v[k] * a).sum(1))

        overlap &= np.abs((d * axis).sum(1)) < radius(i) + radius(j)
    return overlap


def check_overlaps(report: Report, table: str, c: pd.DataFrame, column: str | None = None) -> None:
    """Footprints that overlap in a frame: one ``overlap`` warning per pair of tracks, at the first frame.

    Rows are sorted by frame and x; candidate pairs are rows of the same
    frame whose x differ by less than the largest footprint diagonal, found by
    comparing each row with the next, the one after, ... until none is close.
    Where footprints are turned by a heading, a stationary vehicle's heading
    is noise: a pair with one overlaps only where the discs of their widths
    (each shrunk by the margin) do, the part of a footprint every heading covers.
    """
    need = {"frame", "x", "y", "length", "width"}
    if not need <= set(c.columns):
        return
    still_all = _stationary(c) if "heading" in c else np.zeros(len(c), dtype=bool)
    keep = np.isfinite(c["length"]) & np.isfinite(c["width"]) & (c["length"] > 0) & (c["width"] > 0)
    keep = (keep & np.isfinite(c["x"]) & np.isfinite(c["y"])).to_numpy(bool)
    c, still_all = c[keep], still_all[keep]
    if len(c) < 2:
        return
    heading = c["heading"].to_numpy(float) if "heading" in c else np.zeros(len(c))
    frame, x = c["frame"].to_numpy(float), c["x"].to_numpy(float)
    order = np.lexsort((x, frame))
    frame, x = frame[order], x[order]
    y = c["y"].to_numpy(float)[order]
    h = np.nan_to_num(heading[order])
    still = still_all[order]
    half = np.clip(c[["length", "width"]].to_numpy(float)[order] / 2 - OVERLAP_MARGIN, 0, None)
    ids, rows = c["trackId"].to_numpy()[order], c["row"].to_numpy()[order]
    reach = np.hypot(half[:, 0], half[:, 1])
    span = 2 * reach.max()
    p = np.stack([x, y], 1)
    found_i, found_j = [], []
    for k in range(1, len(x)):
        i = np.arange(len(x) - k)
        j = i + k
        close = (frame[i] == frame[j]) & (x[j] - x[i] < span)
        if not close.any():
            break
        i, j = i[close], j[close]
        near = np.hypot(x[j] - x[i], y[j] - y[i]) < reach[i] + reach[j]
        i, j = i[near], j[near]
        hit = _overlapping(p, half, h, i, j)
        either = still[i] | still[j]
        if either.any():
            disc = np.hypot(x[j] - x[i], y[j] - y[i]) < half[i, 1] + half[j, 1]
            hit = np.where(either, disc, hit)
        found_i.append(i[hit])
        found_j.append(j[hit])
    if not found_i:
        return
    fi, fj = np.concatenate(found_i), np.concatenate(found_j)
    if fi.size == 0:
        return
    a, b = np.minimum(ids[fi], ids[fj]), np.maximum(ids[fi], ids[fj])
    pairs = pd.DataFrame({"a": a, "b": b, "frame": frame[fi], "row": rows[fi]})
    first = pairs.sort_values(["frame", "row"]).drop_duplicates(["a", "b"]).sort_values("row")
    fa, fb, ff = first.a.to_numpy(), first.b.to_numpy(), first.frame.to_numpy()
    report.add_rows(
        table,
        column,
        "overlap",
        first.row.to_numpy(np.int64),
        lambda i: f"tracks {_id(fa[i])} and {_id(fb[i])} overlap, first in frame {_id(ff[i])}",
    )


def check_neighbours(
    report: Report,
    table: str,
    c: pd.DataFrame,
    columns: dict[str, str],
) -> None:
    """Neighbour ids that name no vehicle in that frame, and preceding/following that disagree.

    Args:
        c: Canonical frame with ``row``, ``trackId``, ``frame`` and one column
            per neighbour kind (NaN = none): ``preceding``, ``following``, and
            any of ``leftPreceding`` ... ``rightFollowing``.
        columns: Canonical neighbour column -> the column name to report.
    """
    rows, frames, ids = c["row"].to_numpy(), c["frame"].to_numpy(), c["trackId"].to_numpy()
    present = pd.MultiIndex.from_arrays([ids, frames])
    for kind, name in columns.items():
        if kind not in c:
            continue
        other = c[kind].to_numpy(float)
        has = np.flatnonzero(np.isfinite(other))
        keys = pd.MultiIndex.from_arrays([other[has].astype(np.int64), frames[has]])
        missing = has[~keys.isin(present)].astype(np.int64)
        report.add_rows(
            table,
            name,
            "unknown-neighbour",
            rows[missing] if missing.size else missing,
            lambda i, m=missing, o=other, name=name: (
                f"track {_id(ids[m[i]])} frame {_id(frames[m[i]])}: {name} = {_id(o[m[i]])} is not present in that frame"
            ),
        )
    if "preceding" not in c or "following" not in c:
        return
    index = pd.Series(np.arange(len(c)), index=pd.MultiIndex.from_arrays([ids, frames]))
    index = index[~index.index.duplicated(keep="first")]  # duplicate keys are reported elsewhere
    for kind, back in (("preceding", "following"), ("following", "preceding")):
        other = c[kind].to_numpy(float)
        has = np.flatnonzero(np.isfinite(other))
        if has.size == 0:
            continue
        pos = index.reindex(pd.MultiIndex.from_arrays([other[has].astype(int), frames[has]])).to_numpy()
        known = np.isfinite(pos)
        reverse = np.full(has.size, np.nan)
        reverse[known] = c[back].to_numpy(float)[pos[known].astype(int)]
        bad = has[known & (reverse != ids[has])]
        rev = reverse[known & (reverse != ids[has])]
        report.add_rows(
            table,
            columns.get(kind),
            "neighbour-mismatch",
            rows[bad],
            lambda i, bad=bad, rev=rev, kind=kind, back=back, other=other: (
                f"track {_id(ids[bad[i]])} frame {_id(frames[bad[i]])}: {kind} vehicle {_id(other[bad[i]])} has "
                f"{back} = {'none' if np.isnan(rev[i]) else _id(rev[i])}, not {_id(ids[bad[i]])}"
            ),
        )
