"""Lanes on every row, neighbours and headways between vehicles, footprint overlaps.

Works on a tracks table (one row per track and frame, ground positions and
velocities already smoothed) and the per-track vehicle lengths.

Definitions (see docs/interactions.md):

- ``s_l(v)``: distance along lane ``l``'s centre line of vehicle ``v``'s
  footprint centre; every comparison between two vehicles uses the ego
  vehicle's lane ``l``.
- preceding / following: the nearest vehicle in the same lane with
  ``s_l(other) > s_l(ego)`` / ``< s_l(ego)``.
- left / right lane: the lane next to the ego's lane on that side, with the
  same driving direction. There, *alongside* is the nearest vehicle whose
  extent along the lane overlaps the ego's
  (``|Δs| < (L_ego + L_other) / 2``), *preceding* the nearest one fully
  ahead, *following* the nearest one fully behind.
- ``dhw = s_l(preceding) - s_l(ego) - (L_ego + L_preceding) / 2``: the gap
  from the ego's front bumper to the preceding vehicle's rear bumper (m).
- ``thw = dhw / lonVelocity_ego`` (s), when the ego moves forward
  (``lonVelocity > 0.1 m/s``) and ``dhw > 0``. A negative ``dhw`` means
  the estimated footprints overlap; such tracks carry ``flagOverlap``.
- ``ttc = dhw / (lonVelocity_ego - lonVelocity_preceding)`` (s), only when
  the ego is closing in (closing speed above 0.01 m/s) and ``dhw > 0``.
- stationary vehicles (tracksMeta.stationary): one whose median position
  lies outside every lane has no lane on any row and so is nobody's
  neighbour; one inside a lane (broken down on the road) keeps its lane and
  is the preceding vehicle of the one behind it, with its dhw and ttc.

Example:
    >>> out, changes = annotate(tracks, lane_map, lengths, fps=30.0)  # doctest: +SKIP
"""

from __future__ import annotations

from collections.abc import Collection

import numpy as np
import pandas as pd

from dtdata.dataset.lanes import LaneMap, lane_sequence

__all__ = ["annotate", "overlapping_tracks", "HYSTERESIS_MARGIN_M", "HYSTERESIS_SECONDS"]

#: A lane change needs the centre this far inside the new lane (m) ...
HYSTERESIS_MARGIN_M = 0.3
#: ... for this long (s).
HYSTERESIS_SECONDS = 0.5
_FORWARD_MIN_SPEED = 0.1
_CLOSING_MIN_SPEED = 0.01


def annotate(
    tracks: pd.DataFrame,
    lane_map: LaneMap,
    lengths: dict[int, float],
    fps: float,
    margin_m: float = HYSTERESIS_MARGIN_M,
    min_seconds: float = HYSTERESIS_SECONDS,
    stationary: Collection[int] = (),
) -> tuple[pd.DataFrame, dict[int, int]]:
    """Fill the lane, lon/lat, neighbour and headway columns of a tracks table.

    Args:
        tracks: Tracks table with ``frame``, ``trackId``, ``xCenter``,
            ``yCenter``, velocities and accelerations.
        lane_map: The recording's lanes (may be empty: columns stay null).
        lengths: trackId -> vehicle length in metres (NaN when unknown:
            that vehicle's dhw, thw and ttc stay null).
        fps: Frame rate, for the hysteresis duration.
        margin_m, min_seconds: Lane-change hysteresis.
        stationary: Ids of stationary tracks: one whose median position lies
            outside every lane gets no lane on any row (so no neighbours and
            no headways), however its positions jitter across a lane edge.

    Returns:
        ``(tracks, lane_changes)``: a copy of the table with the columns
        filled, and trackId -> number of lane changes.
    """
    out = tracks.copy()
    changes: dict[int, int] = {}
    if not lane_map.lanes or len(out) == 0:
        return out, changes
    xy = out[["xCenter", "yCenter"]].to_numpy(np.float64)
    along, offset = lane_map.project_all(xy)
    raw, _, _ = lane_map.locate(xy)
    ids = np.array(lane_map.ids)
    col_of = {int(i): k for k, i in enumerate(ids)}
    half = {ln.id: ln.width / 2 for ln in lane_map.lanes}
    lane = np.zeros(len(out), dtype=np.int64)
    min_frames = max(1, int(round(min_seconds * fps)))
    tid = out["trackId"].to_numpy()
    order = np.argsort(tid, kind="stable")
    bounds = np.flatnonzero(np.diff(tid[order])) + 1
    standing = {int(t) for t in stationary}
    for rows in np.split(order, bounds):
        if len(rows) == 0:
            continue
        if int(tid[rows[0]]) in standing and lane_map.locate(np.median(xy[rows], axis=0))[0][0] == 0:
            changes[int(tid[rows[0]])] = 0  # standing beside the road: no lane
            continue
        seq, n = lane_sequence(
            raw[rows], {i: offset[rows, k] for i, k in col_of.items()}, half, margin_m, min_frames
        )
        lane[rows] = seq
        changes[int(tid[rows[0]])] = n
    has = lane > 0
    k = np.array([col_of.get(int(v), 0) for v in lane])
    r = np.arange(len(out))
    out["laneId"] = pd.array(np.where(has, lane, 0), dtype="Int32")
    out.loc[~has, "laneId"] = pd.NA
    out["distanceAlong"] = np.where(has, along[r, k], np.nan)
    out["laneOffset"] = np.where(has, offset[r, k], np.nan)
    tan = np.full((len(out), 2), np.nan)
    for ln in lane_map.lanes:
        sel = lane == ln.id
        if sel.any():
            tan[sel] = ln.project(xy[sel])[2]
    nrm = np.stack([-tan[:, 1], tan[:, 0]], 1)
    v = out[["xVelocity", "yVelocity"]].to_numpy(np.float64)
    a = out[["xAcceleration", "yAcceleration"]].to_numpy(np.float64)
    out["lonVelocity"] = (v * tan).sum(1)
    out["latVelocity"] = (v * nrm).sum(1)
    out["lonAcceleration"] = (a * tan).sum(1)
    out["latAcceleration"] = (a * nrm).sum(1)
    _neighbours(out, lane_map, along, col_of, lengths)
    return out, changes


def _neighbours(
    out: pd.DataFrame, lane_map: LaneMap, along: np.ndarray, col_of: dict[int, int], lengths: dict[int, float]
) -> None:
    n = len(out)
    names = ["precedingId", "followingId", "leftPrecedingId", "leftAlongsideId", "leftFollowingId",
             "rightPrecedingId", "rightAlongsideId", "rightFollowingId"]
    res = {c: np.zeros(n, dtype=np.int64) for c in names}
    dhw = np.full(n, np.nan)
    thw = np.full(n, np.nan)
    ttc = np.full(n, np.nan)
    side = lane_map.neighbours()
    lane_all = out["laneId"].fillna(0).to_numpy(np.int64)
    tid_all = out["trackId"].to_numpy(np.int64)
    length_all = np.array([lengths.get(int(t), np.nan) for t in tid_all])
    lon_all = out["lonVelocity"].to_numpy(np.float64)
    frames = out["frame"].to_numpy()
    order = np.argsort(frames, kind="stable")
    bounds = np.flatnonzero(np.diff(frames[order])) + 1
    for rows in np.split(order, bounds):
        rows = rows[lane_all[rows] > 0]
        if len(rows) < 2:
            continue
        lanes = lane_all[rows]
        for lid in np.unique(lanes):
            ego = rows[lanes == lid]
            c = col_of[int(lid)]
            s = along[:, c]
            left, right = side.get(int(lid), (None, None))
            for kind, other_lane in (("", lid), ("left", left), ("right", right)):
                if other_lane is None:
                    continue
                oth = rows[lanes == other_lane]
                if len(oth) == 0:
                    continue
                ds = s[oth][None, :] - s[ego][:, None]  # (ego, other) along the ego's lane
                half = (length_all[ego][:, None] + length_all[oth][None, :]) / 2
                half = np.where(np.isfinite(half), half, 0.0)
                same = tid_all[ego][:, None] == tid_all[oth][None, :]
                if kind == "":
                    ahead = (ds > 0) & ~same
                    behind = (ds < 0) & ~same
                else:
                    ahead = ds >= half
                    behind = ds <= -half
                    beside = np.abs(ds) < half
                    res[f"{kind}AlongsideId"][ego] = _nearest(np.where(beside, np.abs(ds), np.inf), tid_all[oth])
                pre = _nearest(np.where(ahead, ds, np.inf), tid_all[oth])
                fol = _nearest(np.where(behind, -ds, np.inf), tid_all[oth])
                if kind == "":
                    res["precedingId"][ego] = pre
                    res["followingId"][ego] = fol
                    j = np.argmin(np.where(ahead, ds, np.inf), axis=1)
                    ok = pre > 0
                    e_ok, j_ok = ego[ok], oth[j[ok]]
                    gap = s[j_ok] - s[e_ok] - (length_all[e_ok] + length_all[j_ok]) / 2
                    dhw[e_ok] = gap
                    v = lon_all[e_ok]
                    thw[e_ok] = np.where((v > _FORWARD_MIN_SPEED) & (gap > 0), gap / np.where(v > 0, v, 1.0), np.nan)
                    closing = v - lon_all[j_ok]
                    ttc[e_ok] = np.where(
                        (closing > _CLOSING_MIN_SPEED) & (gap > 0), gap / np.where(closing > 0, closing, 1.0), np.nan
                    )
                else:
                    res[f"{kind}PrecedingId"][ego] = pre
                    res[f"{kind}FollowingId"][ego] = fol
    for c in names:
        out[c] = pd.array(np.where(res[c] > 0, res[c], 0), dtype="Int32")
        out.loc[res[c] == 0, c] = pd.NA
    out["dhw"] = dhw
    out["thw"] = thw
    out["ttc"] = ttc


def _nearest(cost: np.ndarray, ids: np.ndarray) -> np.ndarray:
    """Per row of ``cost`` the id of the smallest finite entry, 0 when none."""
    j = np.argmin(cost, axis=1)
    found = np.isfinite(cost[np.arange(len(cost)), j])
    return np.where(found, ids[j], 0)


def overlapping_tracks(
    tracks: pd.DataFrame, lengths: dict[int, float], widths: dict[int, float], stationary: Collection[int] = ()
) -> set[int]:
    """Track ids whose ground footprint overlaps another vehicle's in some frame.

    Footprints are rectangles of the track's length and width, centred on
    the row's position and turned to its heading; overlap is tested with
    separating axes. A stationary vehicle's heading is noise, so a pair with
    one (``stationary``: track ids) overlaps only where the discs of the two
    widths do, the part of a footprint that every heading covers. Vehicles
    of unknown size are not tested.
    """
    if len(tracks) == 0:
        return set()
    found: set[int] = set()
    standing = {int(t) for t in stationary}
    f = tracks["frame"].to_numpy()
    tid = tracks["trackId"].to_numpy(np.int64)
    xy = tracks[["xCenter", "yCenter"]].to_numpy(np.float64)
    h = np.radians(tracks["heading"].to_numpy(np.float64))
    L = np.array([lengths.get(int(t), np.nan) for t in tid])
    W = np.array([widths.get(int(t), np.nan) for t in tid])
    order = np.argsort(f, kind="stable")
    bounds = np.flatnonzero(np.diff(f[order])) + 1
    for rows in np.split(order, bounds):
        rows = rows[np.isfinite(L[rows]) & np.isfinite(W[rows])]
        if len(rows) < 2:
            continue
        p = xy[rows]
        d = np.hypot(*(p[:, None, :] - p[None, :, :]).transpose(2, 0, 1))
        reach = (np.hypot(L[rows], W[rows])[:, None] + np.hypot(L[rows], W[rows])[None, :]) / 2
        ii, jj = np.nonzero(np.triu(d < reach, 1))
        for i, j in zip(rows[ii], rows[jj], strict=True):
            if tid[i] == tid[j]:
                continue
            if int(tid[i]) in standing or int(tid[j]) in standing:
                hit = bool(np.hypot(*(xy[i] - xy[j])) < (W[i] + W[j]) / 2)
            else:
                hit = _rects_overlap(xy[i], h[i], L[i], W[i], xy[j], h[j], L[j], W[j])
            if hit:
                found.update((int(tid[i]), int(tid[j])))
    return found


def _corners(c: np.ndarray, h: float, length: float, width: float) -> np.ndarray:
    u = np.array([np.cos(h), np.sin(h)]) * length / 2
    v = np.array([-np.sin(h), np.cos(h)]) * width / 2
    return np.stack([c + u + v, c + u - v, c - u - v, c - u + v])


def _rects_overlap(c1, h1, l1, w1, c2, h2, l2, w2) -> bool:  # noqa: ANN001
    a, b = _corners(c1, h1, l1, w1), _corners(c2, h2, l2, w2)
    for h in (h1, h2):
        for ax in (np.array([np.cos(h), np.sin(h)]), np.array([-np.sin(h), np.cos(h)])):
            pa, pb = a @ ax, b @ ax
            if pa.max() <= pb.min() or pb.max() <= pa.min():
                return False
    return True
