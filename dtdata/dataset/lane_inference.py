"""Lanes inferred from the trajectories, on straight and curved roads.

The method, for one road:

1. **A reference line.** With track ids, the path of the moving track that
   gets furthest (first to last position) is the first reference line,
   resampled every ``_LINE_STEP_M``; without them, a straight line along the
   main direction of travel. Rows are projected onto it: ``s`` along the
   line, ``d`` to its left.
2. **Straightened.** Lanes run parallel to the road, so a vehicle that holds
   its lane moves sideways against the reference line only where the line
   strays from the lanes (the first vehicle changed lane, or the road curves
   beyond the line's ends). The median of ``dd/ds`` over the rows driving
   along the line (heading within ``_ALONG_DEG`` of it), in bins of
   ``_BIN_M``, is the slope of that drift; integrated, it moves the line
   onto the lanes (twice). Lanes are then constant offsets from the line.
3. **Lanes.** Per driving direction, the lane centres are the lattice
   ``c0 + k w`` that concentrates the lateral positions of the rows holding
   their lane most (:func:`_lane_lattice`); an unused lane between two used
   ones is kept, a gap of two or more unused lanes splits the direction
   into groups and a group with under ``_MIN_GROUP_SHARE`` of the rows is
   left out. Each lane runs over the stretch its direction's vehicles drove
   (plus ``_SPAN_MARGIN_M``) and reaches ``_LANE_REACH_M`` beyond, so rows
   elsewhere (an intersection's box, a parking lot) get no lane.
4. **Unused lanes at the edges** are found from the lane lines in the
   reference picture when the build gives one (:func:`complete_from_markings`).

With track ids, the rows that no road explains (vehicles crossing it) are
searched for a further road the same way, up to ``_MAX_ROADS``, while they
make up at least ``_MIN_ROAD_SHARE`` of the moving rows. Lanes are numbered
road by road, and within a road in order across it: on a road whose
reference line runs towards +x (or is turned to), lane 1 is the rightmost,
so on a road along x lane 1 has the smallest y.

A lane that no vehicle used at the edge of a carriageway is left out where
no dashed line shows it, which shifts the numbering; declare lanes (centre
lines or markings) when numbers must be stable across recordings.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from dtdata.dataset.lanes import Lane, LaneMap, PictureSampler

__all__ = ["RoadFrame", "complete_from_markings", "infer_lanes"]

# Rows faster than this (m/s) shape the lanes.
_MOVING_SPEED = 2.0
# A lane must hold at least this share of its direction's rows (and 5 rows) to count.
_MIN_LANE_SHARE = 0.01
# Groups of lanes (split by two or more unused lanes) with less than this share are left out.
_MIN_GROUP_SHARE = 0.05
# Rows moving sideways slower than this (m/s) count as holding their lane.
_STEADY_LATERAL_SPEED = 0.2
# Rows heading within this angle of the reference line drive along it.
_ALONG_DEG = 25.0
# Drift bins along the line (m) and their least rows.
_BIN_M = 10.0
_BIN_MIN_ROWS = 5
# Reference and centre lines are sampled this often (m).
_LINE_STEP_M = 2.0
# Lanes run this far past the first and last row of their direction, and reach this far beyond.
_SPAN_MARGIN_M = 5.0
_LANE_REACH_M = 2.0
# Further roads: at most this many in all, each with this share of the moving rows.
_MAX_ROADS = 4
_MIN_ROAD_SHARE = 0.15
# Lane lines in the picture (complete_from_markings): sampled every
# _MARK_STEP_M along the road; a line is dashed when _DASHED_SHARE to
# _SOLID_SHARE of its samples are marked, in dashes of at most _MAX_DASH_M;
# an added lane's centre must be unmarked within _MARK_REACH_M; markings
# must stand _MIN_MARK_CONTRAST grey levels above the road; at most
# _MAX_ADDED_LANES unused lanes are added on each side of a carriageway.
_MARK_STEP_M = 0.25
_MARK_REACH_M = 0.3
_SOLID_SHARE = 0.6
_DASHED_SHARE = 0.12
_MAX_DASH_M = 12.0
_MIN_MARK_CONTRAST = 40.0
_MAX_ADDED_LANES = 3

#: Ground points (N, 2) at ``s`` along and ``d`` left of a reference line.
ToWorld = Callable[[np.ndarray, np.ndarray], np.ndarray]


@dataclass(frozen=True, eq=False)
class RoadFrame:
    """A reference line on the ground and coordinates along (``s``) and left of it (``d``).

    Attributes:
        line: (M, 2) points in metres, M >= 2, no point repeated.
        s0: ``s`` of the first point (``s`` is arc length plus ``s0``).

    Example:
        >>> f = RoadFrame(np.array([[0.0, 0.0], [10.0, 0.0], [20.0, 0.0]]), s0=100.0)
        >>> s, d, _ = f.project(f.to_world(np.array([105.0, 125.0]), np.array([1.0, -2.0])))
        >>> s.round(6).tolist(), d.round(6).tolist()
        ([105.0, 125.0], [1.0, -2.0])
    """

    line: np.ndarray
    s0: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "line", np.asarray(self.line, dtype=np.float64))
        object.__setattr__(self, "_lane", Lane(0, self.line, 1.0))
        # Segments, arc length at each point and the smoothed direction at each point, for to_world.
        seg = np.diff(self.line, axis=0)
        seg_len = np.hypot(*seg.T)
        tan = seg / seg_len[:, None]
        vt = np.r_[tan[:1], tan[:-1] + tan[1:], tan[-1:]]
        vt /= np.hypot(*vt.T)[:, None]
        object.__setattr__(self, "_geometry", (seg, seg_len, np.r_[0.0, np.cumsum(seg_len)], vt))

    @classmethod
    def straight(cls, axis: np.ndarray, s_lo: float, s_hi: float) -> RoadFrame:
        """The line ``s * axis`` from ``s_lo`` to ``s_hi`` (``d`` along the left normal)."""
        a = np.asarray(axis, dtype=np.float64)
        return cls(np.stack([a * s_lo, a * s_hi]), float(s_lo))

    @classmethod
    def along_path(cls, points: np.ndarray, s0: float = 0.0) -> RoadFrame | None:
        """A line through a path, resampled every ``_LINE_STEP_M`` by arc length; None when shorter than two steps."""
        p = np.asarray(points, dtype=np.float64)
        step = np.hypot(*np.diff(p, axis=0).T)
        keep = np.r_[True, step > 1e-6]
        p, arc = p[keep], np.r_[0.0, np.cumsum(step[step > 1e-6])]
        if arc[-1] < 2 * _LINE_STEP_M:
            return None
        t = np.linspace(0.0, arc[-1], int(arc[-1] // _LINE_STEP_M) + 1)
        return cls(np.stack([np.interp(t, arc, p[:, 0]), np.interp(t, arc, p[:, 1])], 1), s0)

    def project(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``s``, ``d`` and the line's unit tangent (N, 2) at the nearest point of each of ``xy``."""
        along, d, tan = self._lane.project(xy)
        return along + self.s0, d, tan

    def to_world(self, s: np.ndarray, d: np.ndarray) -> np.ndarray:
        """Ground points at ``s`` along and ``d`` left of the line (the end segments extended).

        The sideways direction turns smoothly between the line's points (the
        mean of the two segments' normals at each point), so offset lines of
        a curved reference stay smooth.
        """
        c = self.line
        seg, seg_len, arc, vt = self._geometry
        a = np.asarray(s, dtype=np.float64).ravel() - self.s0
        k = np.clip(np.searchsorted(arc, a, side="right") - 1, 0, len(seg) - 1)
        t = (a - arc[k]) / seg_len[k]
        point = c[k] + t[:, None] * seg[k]
        tc = np.clip(t, 0.0, 1.0)[:, None]
        direction = vt[k] * (1 - tc) + vt[k + 1] * tc
        direction /= np.hypot(*direction.T)[:, None]
        normal = np.stack([-direction[:, 1], direction[:, 0]], 1)
        return point + normal * np.asarray(d, dtype=np.float64).ravel()[:, None]


@dataclass(frozen=True)
class _Carriageway:
    """Lane centres (offsets from the road's reference line), their shared width, direction and stretch."""

    centres: np.ndarray
    width: float
    direction: int
    span: tuple[float, float]


def infer_lanes(
    xy: np.ndarray, vxy: np.ndarray, picture: PictureSampler | None = None, track: np.ndarray | None = None
) -> LaneMap:
    """Lanes of the roads in view from the trajectories on them.

    Args:
        xy: (N, 2) ground positions of all rows (m).
        vxy: (N, 2) their velocities (m/s).
        picture: Grey levels of the reference picture at ground points; with
            it, unused lanes at the edges of a carriageway are found from
            their lane lines (:func:`complete_from_markings`).
        track: Track id of each row, the rows of a track in time order; with
            it, reference lines follow curved roads and further roads are
            looked for. Without it the road is taken to be straight.

    Returns:
        The lanes, numbered as the module describes; centre lines sampled
        every 2 m along curved roads.
    """
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    vxy = np.asarray(vxy, dtype=np.float64).reshape(-1, 2)
    moving = np.hypot(vxy[:, 0], vxy[:, 1]) > _MOVING_SPEED
    if moving.sum() < 10:
        return LaneMap([], "inferred", ["too few moving vehicles to infer lanes"])
    warnings: list[str] = []
    remaining = moving.copy()
    # (sort key, centre offset, width, direction, frame, stretch) of every lane found.
    found: list[tuple[tuple[int, float], float, float, int, RoadFrame, tuple[float, float]]] = []
    for road in range(_MAX_ROADS):
        frame = _seed_frame(xy, vxy, remaining, track)
        if frame is None:
            break
        frame, carriageways, explained = _road(frame, xy, vxy, remaining)
        if picture is not None and carriageways:
            carriageways, notes = complete_from_markings(carriageways, frame.to_world, picture)
            warnings.extend(notes)
        chord = frame.line[-1] - frame.line[0]
        flip = -1.0 if chord[0] < -1e-9 or (abs(chord[0]) <= 1e-9 and chord[1] < 0) else 1.0
        for cw in carriageways:
            for c in cw.centres:
                found.append(((road, flip * float(c)), float(c), cw.width, cw.direction, frame, cw.span))
        remaining &= ~explained
        if track is None or not explained.any() or remaining.sum() < max(50, _MIN_ROAD_SHARE * moving.sum()):
            break
    lanes = []
    for i, (_, c, width, direction, frame, (s_lo, s_hi)) in enumerate(sorted(found, key=lambda f: f[0]), start=1):
        s = np.linspace(s_lo, s_hi, max(2, int(math.ceil((s_hi - s_lo) / _LINE_STEP_M)) + 1))
        line = frame.to_world(s, np.full(len(s), c))
        lanes.append(Lane(i, line if direction > 0 else line[::-1], width, _LANE_REACH_M))
    if not lanes:
        warnings.append("no lanes could be inferred from the trajectories")
    return LaneMap(lanes, "inferred", warnings)


def _seed_frame(xy: np.ndarray, vxy: np.ndarray, rows: np.ndarray, track: np.ndarray | None) -> RoadFrame | None:
    """The first reference line of a road among ``rows`` (a mask of moving rows); None when none fits."""
    if rows.sum() < 10:
        return None
    if track is None:
        v = vxy[rows]
        m = np.einsum("ni,nj->ij", v, v) / len(v)
        w, vec = np.linalg.eigh(m)
        axis = vec[:, int(np.argmax(w))]
        # Then the median direction near it, which lane changes do not tilt.
        theta0 = np.arctan2(axis[1], axis[0])
        dev = (np.arctan2(v[:, 1], v[:, 0]) - theta0 + np.pi / 2) % np.pi - np.pi / 2
        theta = theta0 + float(np.median(dev))
        axis = np.array([np.cos(theta), np.sin(theta)])
        if axis[0] < -1e-9 or (abs(axis[0]) <= 1e-9 and axis[1] < 0):
            axis = -axis
        s = xy[rows] @ axis
        return RoadFrame.straight(axis, float(s.min()) - _SPAN_MARGIN_M, float(s.max()) + _SPAN_MARGIN_M)
    idx = np.flatnonzero(rows)
    tid = np.asarray(track)[idx]
    order = np.argsort(tid, kind="stable")
    best, best_reach = None, 0.0
    for part in np.split(idx[order], np.flatnonzero(np.diff(tid[order])) + 1):
        if len(part) < 10:
            continue
        reach = float(np.hypot(*(xy[part[-1]] - xy[part[0]])))
        if reach > best_reach:
            best, best_reach = part, reach
    if best is None:
        return None
    path = xy[best]
    # A light moving mean removes the last jitter of the positions.
    k = min(9, len(path) // 2 * 2 - 1)
    if k >= 3:
        kernel = np.ones(k) / k
        inner = np.stack([np.convolve(path[:, j], kernel, mode="valid") for j in range(2)], 1)
        path = np.concatenate([path[:1], inner, path[-1:]])
    return RoadFrame.along_path(path)


def _road(
    frame: RoadFrame, xy: np.ndarray, vxy: np.ndarray, rows: np.ndarray
) -> tuple[RoadFrame, list[_Carriageway], np.ndarray]:
    """Straighten ``frame`` along the lanes and find the carriageways of its road.

    Returns:
        The corrected reference line, the carriageways along it, and the
        mask of rows (among ``rows``) that drive along it.
    """

    def along_rows(f: RoadFrame) -> tuple[np.ndarray, ...]:
        """Rows driving along ``f``: index, s, d, direction, holding their lane, dd/ds."""
        idx = np.flatnonzero(rows)
        s, d, tan = f.project(xy[idx])
        v = vxy[idx]
        speed = np.hypot(v[:, 0], v[:, 1])
        lon = (v * tan).sum(1)
        lat = tan[:, 0] * v[:, 1] - tan[:, 1] * v[:, 0]
        ok = np.abs(lon) >= math.cos(math.radians(_ALONG_DEG)) * speed
        return (
            idx[ok],
            s[ok],
            d[ok],
            np.sign(lon[ok]).astype(int),
            np.abs(lat[ok]) < _STEADY_LATERAL_SPEED,
            lat[ok] / lon[ok],
        )

    idx, s, d, sign, steady, slope = along_rows(frame)
    if len(idx) < 10:
        return frame, [], np.zeros(len(xy), dtype=bool)
    for _ in range(2):
        drift = _drift(s, slope)
        lo, hi = float(s.min()) - _SPAN_MARGIN_M, float(s.max()) + _SPAN_MARGIN_M
        grid = np.linspace(lo, hi, max(2, int(math.ceil((hi - lo) / _LINE_STEP_M)) + 1))
        frame = RoadFrame(frame.to_world(grid, drift(grid)), lo)
        idx, s, d, sign, steady, slope = along_rows(frame)
    # Rows holding their lane set each direction's lattice (all of its rows where fewer than 10 do).
    fit = {dr: d[(sign == dr) & steady] if np.sum((sign == dr) & steady) >= 10 else d[sign == dr] for dr in (1, -1)}
    width = _lattice_spacing([fit[dr] for dr in (1, -1) if np.sum(sign == dr) >= 10])
    carriageways = []
    for direction in (1, -1):
        sel = sign == direction
        if sel.sum() < 10:
            continue
        centres = _lane_lattice(fit[direction], d[sel], width)
        if len(centres):
            span = (float(s[sel].min()) - _SPAN_MARGIN_M, float(s[sel].max()) + _SPAN_MARGIN_M)
            carriageways.append(_Carriageway(centres, width, direction, span))
    explained = np.zeros(len(xy), dtype=bool)
    explained[idx] = True
    return frame, carriageways, explained


def _lattice_spacing(groups: list[np.ndarray]) -> float:
    """The lane spacing (2.6 to 4.5 m) that concentrates ``d mod w`` most; 3.5 m for single clusters.

    Each group (a carriageway's lateral positions) has its own phase; the
    concentrations are averaged, weighted by rows, since the lanes of one
    road share a width: a carriageway whose vehicles held a single lane
    does not set the spacing.
    """
    widths = np.arange(2.6, 4.5001, 0.01)
    total = sum(len(g) for g in groups)
    if total == 0:
        return 3.5
    score = sum(
        np.abs(np.exp(2j * np.pi * np.asarray(g, dtype=np.float64)[None, :] / widths[:, None]).sum(axis=1))
        for g in groups
        if len(g)
    ) / total
    return float(widths[int(np.argmax(score))]) if np.ptp(score) > 0.05 else 3.5


def _drift(s: np.ndarray, slope: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
    """Sideways drift of the lanes from the reference line along it, in metres.

    ``slope`` is each row's ``dd/ds`` (lateral over longitudinal velocity
    against the line). Vehicles that hold their lane move sideways against
    the line exactly as much as the line strays from the lanes, so the
    median slope in bins of ``_BIN_M`` (bins of at least ``_BIN_MIN_ROWS``
    rows; lane changes are a minority) is the slope of the drift.
    Integrated along the line it gives the drift, held at the end bins'
    slopes beyond them; its median is 0.
    """
    s = np.asarray(s, dtype=np.float64)
    b = np.floor(s / _BIN_M).astype(np.int64)
    at, med = [], []
    for k in np.unique(b):
        sel = b == k
        if sel.sum() >= _BIN_MIN_ROWS:
            at.append(float(np.mean(s[sel])))
            med.append(float(np.median(slope[sel])))
    if len(at) < 2:
        return lambda q: np.zeros(len(np.asarray(q)))
    grid = np.arange(s.min() - _BIN_M, s.max() + _BIN_M + 1e-9, 0.5)
    e = np.r_[0.0, np.cumsum(np.interp(grid[:-1] + 0.25, at, med) * 0.5)]
    e -= np.median(np.interp(s, grid, e))
    lo_slope, hi_slope = med[0], med[-1]

    def drift(q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, dtype=np.float64)
        out = np.interp(q, grid, e)
        out = np.where(q < grid[0], e[0] + (q - grid[0]) * lo_slope, out)
        return np.where(q > grid[-1], e[-1] + (q - grid[-1]) * hi_slope, out)

    return drift


def complete_from_markings(
    carriageways: list[_Carriageway], to_world: ToWorld, picture: PictureSampler
) -> tuple[list[_Carriageway], list[str]]:
    """Add the lanes no vehicle used at the edges of each carriageway, from the lane lines.

    Lane centres are lateral offsets ``d`` from the road's reference line
    (``to_world(s, d)`` gives the ground points); each carriageway is
    sampled every ``_MARK_STEP_M`` along its stretch. A sample is marked
    when it is brighter than halfway between the road (the grey at the used
    lanes' centres) and the lane lines (the 95th percentile of the brightest
    grey across the used lanes' boundaries). Beyond the outermost used lane
    on either side of a carriageway, the line is looked for between 0.3 and
    0.7 lane widths out (where the most samples are marked), so that a lane
    width from the traffic a little off still finds it. A dashed line
    (marked on ``_DASHED_SHARE`` to ``_SOLID_SHARE`` of the samples, in at
    least two dashes, none longer than ``_MAX_DASH_M``) means another lane,
    centred half a lane width past the line; it is added when its centre is
    unmarked road in the picture and no other lane is within 0.75 lane
    widths. Anything else (a solid line, even one with a gap; no line; the
    picture's edge) ends the carriageway. Nothing is added when the lines
    stand less than ``_MIN_MARK_CONTRAST`` above the road.

    Returns:
        The carriageways with their added lanes, and one note per added
        lane (a ground point in its middle) for the lane map's messages.
    """
    # The stretch that the vehicles drove, without the margin added to the lanes.
    lo = min(cw.span[0] for cw in carriageways) + _SPAN_MARGIN_M
    hi = max(cw.span[1] for cw in carriageways) - _SPAN_MARGIN_M
    s = np.arange(lo, hi + 1e-9, _MARK_STEP_M)
    if len(s) < 4:
        return carriageways, []

    def grey(offsets: np.ndarray) -> np.ndarray:
        """(len(offsets), len(s)) grey levels along lines at these lateral offsets."""
        ss = np.broadcast_to(s[None, :], (len(offsets), len(s)))
        dd = np.broadcast_to(np.asarray(offsets, dtype=np.float64)[:, None], (len(offsets), len(s)))
        pts = to_world(ss.ravel(), dd.ravel())
        return np.asarray(picture(pts), np.float64).reshape(len(offsets), len(s))

    def window(edge: float, side: float, w: float) -> tuple[np.ndarray, np.ndarray]:
        """Lateral offsets 0.3 to 0.7 lane widths beyond ``edge`` and their grey levels."""
        offsets = edge + side * np.arange(0.3 * w, 0.7 * w + 1e-9, 0.05)
        return offsets, grey(offsets)

    centres_all = np.concatenate([cw.centres for cw in carriageways])
    at_centres = grey(centres_all)
    brightest = []
    for cw in carriageways:
        for c in cw.centres:
            for side in (-1.0, 1.0):
                g = window(float(c), side, cw.width)[1]
                seen = np.isfinite(g).all(axis=0)
                brightest.append(g[:, seen].max(axis=0))
    lines = np.concatenate(brightest)
    if not np.isfinite(at_centres).any() or not len(lines):
        return carriageways, []
    road, bright = float(np.nanmedian(at_centres)), float(np.percentile(lines, 95))
    if bright - road < _MIN_MARK_CONTRAST:
        return carriageways, []
    level = road + 0.5 * (bright - road)

    def line_beyond(edge: float, side: float, w: float) -> tuple[float, str]:
        """Position and kind (``dashed``, ``other``) of the lane line beyond ``edge``."""
        offsets, g = window(edge, side, w)
        seen = np.isfinite(g).all(axis=0)
        if seen.mean() < 0.5:
            return float("nan"), "other"
        marked = g[:, seen] > level
        k = int(np.argmax(marked.mean(axis=1)))
        # The line's samples: marked within 0.1 m of where most are.
        on = marked[max(0, k - 2) : k + 3].any(axis=0)
        edges = np.flatnonzero(np.diff(np.r_[0, on.astype(np.int8), 0]))
        runs = (edges[1::2] - edges[::2]) * _MARK_STEP_M
        dashes = runs[runs >= 1.0]
        dashed = _DASHED_SHARE <= on.mean() < _SOLID_SHARE and len(dashes) >= 2 and runs.max() <= _MAX_DASH_M
        return float(offsets[k]), "dashed" if dashed else "other"

    def unmarked(c: float) -> bool:
        g = grey(c + np.arange(-_MARK_REACH_M, _MARK_REACH_M + 1e-9, 0.05))
        seen = np.isfinite(g).all(axis=0)
        return bool(seen.mean() >= 0.5 and np.mean(g[:, seen].max(axis=0) > level) < _DASHED_SHARE)

    out: list[_Carriageway] = []
    notes: list[str] = []
    taken = list(centres_all)
    for cw in carriageways:
        w = cw.width
        added: list[float] = []
        for side in (-1.0, 1.0):
            edge = float(cw.centres.min() if side < 0 else cw.centres.max())
            for _ in range(_MAX_ADDED_LANES):
                at, kind = line_beyond(edge, side, w)
                if kind != "dashed":
                    break  # a solid line, no line, or off the picture: the carriageway ends
                cand = at + side * w / 2
                if not unmarked(cand) or min(abs(cand - t) for t in taken) < 0.75 * w:
                    break
                added.append(cand)
                taken.append(cand)
                edge = cand
        for c in sorted(added):
            x, y = to_world(np.array([(cw.span[0] + cw.span[1]) / 2]), np.array([c]))[0]
            notes.append(
                f"lane through ({x:.1f}, {y:.1f}) m added from the lane lines in the picture: no vehicle used it"
            )
        out.append(_Carriageway(np.sort(np.r_[cw.centres, added]), w, cw.direction, cw.span))
    return out, notes


def _lane_lattice(d: np.ndarray, d_all: np.ndarray, w: float) -> np.ndarray:
    """Lane centres of one direction as a regular lattice ``c0 + k w`` fitted to lateral positions.

    The phase ``c0`` is the one that concentrates ``d mod w`` most (the
    angle of the mean of ``exp(2 pi i d / w)``; ``d`` are rows of vehicles
    holding their lane, ``w`` the road's spacing from
    :func:`_lattice_spacing`). Lanes are the lattice points that ``d_all``
    occupies with at least ``_MIN_LANE_SHARE`` of its rows, with a single
    unused lattice point between two used ones filled in (an empty lane
    between two used ones still gets its number). Two or more unused
    points in a row split the lanes into groups; a group with less than
    ``_MIN_GROUP_SHARE`` of the rows is left out (a parking aisle or a side
    road is not a lane of this carriageway).
    """
    d = np.asarray(d, dtype=np.float64)
    c0 = float(np.angle(np.exp(2j * np.pi * d / w).mean()) / (2 * np.pi) * w)
    idx = np.round((np.asarray(d_all, dtype=np.float64) - c0) / w).astype(np.int64)
    counts = np.bincount(idx - idx.min())
    used = np.flatnonzero(counts >= max(_MIN_LANE_SHARE * len(idx), 5))
    if len(used) == 0:
        return np.array([])
    groups = np.split(used, np.flatnonzero(np.diff(used) > 2) + 1)
    keep = [np.arange(g[0], g[-1] + 1) for g in groups if counts[g[0] : g[-1] + 1].sum() >= _MIN_GROUP_SHARE * len(idx)]
    if not keep:
        return np.array([])
    return c0 + w * (np.concatenate(keep) + idx.min())
