"""Lanes: declared in the recipe or inferred from the trajectories, and where each row is.

A lane is a centre line on the ground (metres), ordered in its driving
direction, and a width. Every row of a recording gets

- ``laneId``: the lane whose centre line is nearest, among the lanes the
  footprint centre lies inside (``|offset| <= width / 2``), after hysteresis;
- ``distanceAlong``: the arc length of the nearest point on that lane's
  centre line, from its first point;
- ``laneOffset``: the signed distance from that centre line, positive to the
  left of the driving direction.

Lane changes are counted with hysteresis: a vehicle changes lane only once
its centre is at least ``margin_m`` inside the new lane for ``min_frames``
frames in a row, so a vehicle driving on a marking does not change lanes
every frame. The recorded ``laneId`` switches at the frame where the centre
crossed into the new lane for good.

Inferred lanes assume a straight road section: the road axis is the main
direction of travel, and each direction's lanes are a regular lattice of
lateral positions fitted to its vehicles (lanes of one carriageway share a
width). A lane that no vehicle used is found from the picture when the
build gives one (the reference frame): beyond the outermost used lane of a
carriageway, a dashed line about half a lane width out marks another lane,
and a solid line or none ends the carriageway (:func:`complete_from_markings`).
Without a picture, or on a road whose lane lines are not dashed, an unused
lane at the edge of a carriageway is left out, which shifts the numbering;
declare lanes (centre lines or markings) when numbers must be stable across
recordings, and for curved roads.

Example:
    >>> import numpy as np
    >>> lanes = LaneMap([Lane(1, np.array([[0.0, 0.0], [100.0, 0.0]]), 3.5)], "declared")
    >>> lane, along, offset = lanes.locate(np.array([[10.0, 1.0]]))
    >>> int(lane[0]), float(along[0]), float(offset[0])
    (1, 10.0, 1.0)
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from dtdata.errors import RecipeError

__all__ = ["Lane", "LaneMap", "complete_from_markings", "infer_lanes", "lanes_from_markings", "lane_sequence"]

#: Grey level of the reference picture at ground points (N, 2) in metres: (N,) values, NaN outside it.
PictureSampler = Callable[[np.ndarray], np.ndarray]

# A lane must hold at least this share of its direction's steady rows (and 5 rows) to count.
_MIN_LANE_SHARE = 0.01
# Rows moving sideways slower than this (m/s) count as holding their lane.
_STEADY_LATERAL_SPEED = 0.2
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


@dataclass(frozen=True)
class Lane:
    """One lane.

    Attributes:
        id: 1-based lane id as written to the tables.
        centerline: (M, 2) ground points in metres, M >= 2, ordered in the
            driving direction.
        width: Lane width in metres.
    """

    id: int
    centerline: np.ndarray
    width: float

    def __post_init__(self) -> None:
        c = np.asarray(self.centerline, dtype=np.float64)
        if c.ndim != 2 or c.shape[1] != 2 or len(c) < 2:
            raise ValueError(f"lane {self.id}: centre line needs at least two [x, y] points")
        seg = np.hypot(*np.diff(c, axis=0).T)
        if np.any(seg <= 0):
            raise ValueError(f"lane {self.id}: centre line repeats a point")
        if not self.width > 0:
            raise ValueError(f"lane {self.id}: width must be positive, got {self.width}")
        object.__setattr__(self, "centerline", c)

    def project(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Nearest point on the centre line for each of ``xy`` (N, 2).

        Returns:
            ``along`` (arc length, m), ``offset`` (signed, left positive, m)
            and ``tangent`` (N, 2) unit direction of the lane there.
        """
        c = self.centerline
        a, b = c[:-1], c[1:]
        d = b - a
        seg_len = np.hypot(d[:, 0], d[:, 1])
        start = np.r_[0.0, np.cumsum(seg_len)[:-1]]
        p = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        rel = p[:, None, :] - a[None]
        t = (rel * d[None]).sum(-1) / seg_len**2
        # The first and last segments extend beyond the ends, so points just
        # past the centre line's ends still get a sensible position.
        lo = np.where(np.arange(len(a)) == 0, -np.inf, 0.0)
        hi = np.where(np.arange(len(a)) == len(a) - 1, np.inf, 1.0)
        t = np.clip(t, lo, hi)
        near = a[None] + t[..., None] * d[None]
        dist = np.hypot(*(p[:, None, :] - near).transpose(2, 0, 1))
        k = np.argmin(dist, axis=1)
        rows = np.arange(len(p))
        tan = d[k] / seg_len[k, None]
        along = start[k] + t[rows, k] * seg_len[k]
        rel_k = p - near[rows, k]
        offset = tan[:, 0] * rel_k[:, 1] - tan[:, 1] * rel_k[:, 0]
        return along, offset, tan


@dataclass(frozen=True)
class LaneMap:
    """The lanes of one recording.

    Attributes:
        lanes: The lanes, ids unique.
        source: ``declared`` or ``inferred``.
        warnings: Problems noticed while building the map (for the manifest).
    """

    lanes: list[Lane]
    source: str
    warnings: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        ids = [ln.id for ln in self.lanes]
        if len(set(ids)) != len(ids):
            raise ValueError(f"lane ids must be unique, got {ids}")

    @property
    def ids(self) -> list[int]:
        return [ln.id for ln in self.lanes]

    def lane(self, lane_id: int) -> Lane:
        for ln in self.lanes:
            if ln.id == lane_id:
                return ln
        raise KeyError(lane_id)

    def project_all(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``along`` and ``offset`` (N, L) of every point on every lane, lanes in map order."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        if not self.lanes:
            return np.zeros((len(xy), 0)), np.zeros((len(xy), 0))
        pr = [ln.project(xy) for ln in self.lanes]
        return np.stack([p[0] for p in pr], 1), np.stack([p[1] for p in pr], 1)

    def locate(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Raw lane of each point (no hysteresis).

        Returns:
            ``lane`` (N,) lane id or 0 outside every lane, ``along`` and
            ``offset`` (N,) on that lane (NaN outside every lane).
        """
        along, offset = self.project_all(xy)
        n = len(along)
        lane = np.zeros(n, dtype=np.int64)
        a = np.full(n, np.nan)
        o = np.full(n, np.nan)
        if not self.lanes:
            return lane, a, o
        half = np.array([ln.width / 2 for ln in self.lanes])
        score = np.where(np.abs(offset) <= half[None], np.abs(offset), np.inf)
        k = np.argmin(score, axis=1)
        inside = np.isfinite(score[np.arange(n), k])
        ids = np.array(self.ids)
        lane[inside] = ids[k[inside]]
        a[inside] = along[inside, k[inside]]
        o[inside] = offset[inside, k[inside]]
        return lane, a, o

    def direction_x(self, lane_id: int) -> float:
        """x component of the lane's mean driving direction (unit)."""
        c = self.lane(lane_id).centerline
        d = c[-1] - c[0]
        return float(d[0] / np.hypot(*d))

    def neighbours(self) -> dict[int, tuple[int | None, int | None]]:
        """Per lane id: (left lane id, right lane id) with the same driving direction, or None.

        A lane is the left neighbour of another when it runs the same way
        and its centre line lies to the left by about the mean of the two
        widths (within 40 %) at the middle of the other lane.
        """
        out: dict[int, tuple[int | None, int | None]] = {}
        for ln in self.lanes:
            c = ln.centerline
            seg = np.hypot(*np.diff(c, axis=0).T)
            mid_s = seg.sum() / 2
            k = int(np.searchsorted(np.cumsum(seg), mid_s))
            frac = (mid_s - (np.cumsum(seg)[k] - seg[k])) / seg[k]
            mid = c[k] + frac * (c[k + 1] - c[k])
            tan = (c[k + 1] - c[k]) / seg[k]
            left = right = None
            best_l = best_r = np.inf
            for other in self.lanes:
                if other.id == ln.id:
                    continue
                _, off, otan = other.project(mid[None])
                if float(otan[0] @ tan) < 0.5:
                    continue
                expect = (ln.width + other.width) / 2
                gap = -float(off[0])  # other's centre line as seen from ln: left positive
                if abs(gap - expect) <= 0.4 * expect and abs(gap) < best_l:
                    left, best_l = other.id, abs(gap)
                if abs(-gap - expect) <= 0.4 * expect and abs(gap) < best_r:
                    right, best_r = other.id, abs(gap)
            out[ln.id] = (left, right)
        return out


def lanes_from_markings(
    carriageways: Sequence[Sequence[np.ndarray]], first_id: int = 1, where: str = "lanes.markings"
) -> list[Lane]:
    """Lanes between consecutive marking lines.

    Args:
        carriageways: For each carriageway, its marking lines across the
            road in order, each (M, 2) in metres and ordered in that
            carriageway's driving direction. Lane ``i`` lies between lines
            ``i`` and ``i + 1``.
        first_id: Id of the first lane; later lanes count on.
        where: Field path for error messages.

    Returns:
        The lanes, centre lines half-way between their two markings
        (both resampled to 50 points by arc length), widths the mean
        distance between them.
    """
    lanes: list[Lane] = []
    next_id = first_id
    for ci, lines in enumerate(carriageways):
        if len(lines) < 2:
            raise RecipeError(f"{where}[{ci}]: expected at least two marking lines, got {len(lines)}")
        res = [_resample(np.asarray(m, dtype=np.float64), 50, f"{where}[{ci}][{j}]") for j, m in enumerate(lines)]
        for j in range(len(res) - 1):
            a, b = res[j], res[j + 1]
            if float(np.sum((a[-1] - a[0]) * (b[-1] - b[0]))) <= 0:
                raise RecipeError(f"{where}[{ci}][{j + 1}]: marking runs the other way from {where}[{ci}][{j}]")
            width = float(np.mean(np.hypot(*(a - b).T)))
            lanes.append(Lane(next_id, (a + b) / 2, width))
            next_id += 1
    return lanes


def _resample(line: np.ndarray, n: int, where: str) -> np.ndarray:
    if line.ndim != 2 or line.shape[1] != 2 or len(line) < 2:
        raise RecipeError(f"{where}: expected a line of at least two [x, y] points")
    seg = np.hypot(*np.diff(line, axis=0).T)
    s = np.r_[0.0, np.cumsum(seg)]
    if s[-1] <= 0:
        raise RecipeError(f"{where}: the line has no length")
    t = np.linspace(0, s[-1], n)
    return np.stack([np.interp(t, s, line[:, 0]), np.interp(t, s, line[:, 1])], 1)


def infer_lanes(xy: np.ndarray, vxy: np.ndarray, picture: PictureSampler | None = None) -> LaneMap:
    """Lanes of a straight road section from the trajectories on it.

    Args:
        xy: (N, 2) ground positions of all rows (m).
        vxy: (N, 2) their velocities (m/s).
        picture: Grey levels of the reference picture at ground points; with
            it, unused lanes at the edges of a carriageway are found from
            their lane lines (:func:`complete_from_markings`).

    Returns:
        A map of straight lanes, numbered in order of increasing lateral
        position across the road axis (the axis points along +x, or +y for
        a road along y): on a road along x, lane 1 has the smallest y.
    """
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    vxy = np.asarray(vxy, dtype=np.float64).reshape(-1, 2)
    moving = np.hypot(vxy[:, 0], vxy[:, 1]) > 2.0
    if moving.sum() < 10:
        return LaneMap([], "inferred", ["too few moving vehicles to infer lanes"])
    v = vxy[moving]
    # Axis of travel: main direction of the velocities, sign-free.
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
    normal = np.array([-axis[1], axis[0]])
    s = xy @ axis
    d = xy @ normal
    sign = np.sign(vxy @ axis)
    smin, smax = float(s.min()) - 5.0, float(s.max()) + 5.0
    carriageways: list[tuple[np.ndarray, float, int]] = []  # (lateral centres, width, direction)
    warnings: list[str] = []
    for direction in (+1, -1):
        sel = moving & (sign == direction)
        if sel.sum() < 10:
            continue
        # Rows of vehicles holding their lane; lane changes blur the clusters.
        steady = sel & (np.abs(vxy @ normal) < _STEADY_LATERAL_SPEED)
        centres, width = _lane_lattice(d[steady] if steady.sum() >= 10 else d[sel], d[sel])
        if len(centres):
            carriageways.append((centres, width, direction))
    if picture is not None and carriageways:
        carriageways, notes = complete_from_markings(
            carriageways, axis, normal, (float(s.min()), float(s.max())), picture
        )
        warnings.extend(notes)
    found = sorted((float(c), w, direction) for centres, w, direction in carriageways for c in centres)
    lanes = []
    for i, (c, width, direction) in enumerate(found, start=1):
        p0 = axis * smin + normal * c
        p1 = axis * smax + normal * c
        line = np.stack([p0, p1]) if direction > 0 else np.stack([p1, p0])
        lanes.append(Lane(i, line, width))
    if not lanes:
        warnings.append("no lanes could be inferred from the trajectories")
    return LaneMap(lanes, "inferred", warnings)


def complete_from_markings(
    carriageways: list[tuple[np.ndarray, float, int]],
    axis: np.ndarray,
    normal: np.ndarray,
    span: tuple[float, float],
    picture: PictureSampler,
) -> tuple[list[tuple[np.ndarray, float, int]], list[str]]:
    """Add the lanes no vehicle used at the edges of each carriageway, from the lane lines.

    Lane centres are lateral offsets along ``normal`` (ground metres from the
    origin); ``span`` is the stretch along ``axis`` that the trajectories
    cover, sampled every ``_MARK_STEP_M``. A sample is marked when it is
    brighter than halfway between the road (the grey at the used lanes'
    centres) and the lane lines (the 95th percentile of the brightest grey
    across the used lanes' boundaries). Beyond the outermost used lane on
    either side of a carriageway, the line is looked for between 0.3 and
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
        lane (lateral offset and direction) for the lane map's messages.
    """
    s = np.arange(span[0], span[1] + 1e-9, _MARK_STEP_M)
    if len(s) < 4:
        return carriageways, []

    def grey(offsets: np.ndarray) -> np.ndarray:
        """(len(offsets), len(s)) grey levels along lines at these lateral offsets."""
        pts = axis[None, None, :] * s[None, :, None] + normal[None, None, :] * offsets[:, None, None]
        return np.asarray(picture(pts.reshape(-1, 2)), np.float64).reshape(len(offsets), len(s))

    def window(edge: float, side: float, w: float) -> tuple[np.ndarray, np.ndarray]:
        """Lateral offsets 0.3 to 0.7 lane widths beyond ``edge`` and their grey levels."""
        offsets = edge + side * np.arange(0.3 * w, 0.7 * w + 1e-9, 0.05)
        return offsets, grey(offsets)

    centres_all = np.concatenate([c for c, _, _ in carriageways])
    at_centres = grey(centres_all)
    brightest = []
    for centres, w, _ in carriageways:
        for c in centres:
            for side in (-1.0, 1.0):
                g = window(float(c), side, w)[1]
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

    out: list[tuple[np.ndarray, float, int]] = []
    notes: list[str] = []
    taken = list(centres_all)
    for centres, w, direction in carriageways:
        added: list[float] = []
        for side in (-1.0, 1.0):
            edge = float(centres.min() if side < 0 else centres.max())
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
            notes.append(
                f"lane at lateral offset {c:.2f} m (direction {'+' if direction > 0 else '-'}) added from the "
                "lane lines in the picture: no vehicle used it"
            )
        out.append((np.sort(np.r_[centres, added]), w, direction))
    return out, notes


def _lane_lattice(d: np.ndarray, d_all: np.ndarray) -> tuple[np.ndarray, float]:
    """Lane centres of one direction as a regular lattice ``c0 + k w`` fitted to lateral positions.

    Lanes of one carriageway share a width, so the lateral positions of its
    vehicles cluster at a regular spacing. The spacing ``w`` (2.6 to 4.5 m)
    and phase ``c0`` are the ones that concentrate ``d mod w`` most (the
    length of the mean of ``exp(2 pi i d / w)``); lanes are the lattice
    points between the outermost ones that ``d_all`` occupies, so an empty
    lane between two used ones still gets its number. Spacing and phase come
    from ``d`` (rows of vehicles holding their lane); a single cluster there
    gives the spacing 3.5 m.
    """
    d = np.asarray(d, dtype=np.float64)
    widths = np.arange(2.6, 4.5001, 0.01)
    z = np.exp(2j * np.pi * d[None, :] / widths[:, None]).mean(axis=1)
    k = int(np.argmax(np.abs(z)))
    # One cluster concentrates equally well at every spacing.
    w = float(widths[k]) if np.ptp(np.abs(z)) > 0.05 else 3.5
    z[k] = np.exp(2j * np.pi * d / w).mean()
    c0 = float(np.angle(z[k]) / (2 * np.pi) * w)
    idx = np.round((np.asarray(d_all, dtype=np.float64) - c0) / w).astype(np.int64)
    counts = np.bincount(idx - idx.min())
    used = np.flatnonzero(counts >= max(_MIN_LANE_SHARE * len(idx), 5)) + idx.min()
    if len(used) == 0:
        return np.array([]), w
    centres = c0 + w * np.arange(used.min(), used.max() + 1)
    return centres, w


def lane_sequence(
    raw_lane: np.ndarray, offset_in: dict[int, np.ndarray], half_width: dict[int, float], margin_m: float, min_frames: int
) -> tuple[np.ndarray, int]:
    """Lane of each row of one track after hysteresis, and the number of lane changes.

    Args:
        raw_lane: (N,) raw lane id per row (0 outside every lane).
        offset_in: lane id -> (N,) offset of each row from that lane's centre line.
        half_width: lane id -> half of its width.
        margin_m: How far inside the new lane the centre must be.
        min_frames: For how many consecutive rows.

    Returns:
        ``(lanes, changes)``: (N,) lane id per row (0 until the first lane
        is entered and where a row lies outside every lane), and the count of
        confirmed changes.
    """
    n = len(raw_lane)
    out = np.zeros(n, dtype=np.int64)
    state = 0
    changes = 0
    run_lane, run_start, run_len = 0, 0, 0
    for i in range(n):
        r = int(raw_lane[i])
        deep = r != 0 and abs(offset_in[r][i]) <= half_width[r] - margin_m
        if r != 0 and r != state:
            if r == run_lane:
                run_len += 1 if deep else 0
            else:
                # The crossing starts at the first row in the candidate lane.
                run_lane, run_start, run_len = r, i, 1 if deep else 0
            if state == 0 or run_len >= min_frames:
                if state != 0:
                    changes += 1
                out[run_start:i] = r
                state = r
                run_lane, run_len = 0, 0
        elif r == state:
            run_lane, run_len = 0, 0
        out[i] = state if r != 0 else 0
    return out, changes


def lane_map_for(  # noqa: ANN001
    spec, to_ground, xy: np.ndarray, vxy: np.ndarray, where: str = "lanes", picture: PictureSampler | None = None
) -> LaneMap:
    """The lanes of a recording: declared ones mapped to the ground, else inferred.

    Args:
        spec: A :class:`dtdata.recipe.LaneSpec` or None (infer).
        to_ground: Maps (N, 2) reference pixels to ground metres.
        xy, vxy: Ground positions and velocities of all rows, for inference.
        where: Field path for error messages.
        picture: Grey levels of the reference picture at ground points, for
            inference (see :func:`infer_lanes`).
    """
    if spec is None:
        return infer_lanes(xy, vxy, picture)

    def ground(points) -> np.ndarray:  # noqa: ANN001
        p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        return to_ground(p) if spec.space == "reference" else p

    try:
        if spec.centerlines:
            lanes = [
                Lane(lid if lid is not None else i, ground(pts), width)
                for i, (lid, pts, width) in enumerate(spec.centerlines, start=1)
            ]
        else:
            lanes = lanes_from_markings([[ground(m) for m in cw] for cw in spec.markings], where=f"{where}.markings")
        lane_map = LaneMap(lanes, "declared")
    except ValueError as exc:
        raise RecipeError(f"{where}: {exc}") from None
    if len(xy):
        raw, _, _ = lane_map.locate(xy)
        outside = float(np.mean(raw == 0))
        if outside > 0.2:
            lane_map.warnings.append(
                f"{where}: {outside:.0%} of the rows lie outside every declared lane; "
                "the lanes may not cover the road"
            )
    return lane_map
