"""Lanes: declared in the recipe or inferred from the trajectories, and where each row is.

A lane is a centre line on the ground (metres), ordered in its driving
direction, and a width. Every row of a recording gets

- ``laneId``: the lane whose centre line is nearest, among the lanes the
  footprint centre lies inside (``|offset| <= width / 2``, and no further
  than the lane's ``reach`` beyond its ends), after hysteresis;
- ``distanceAlong``: the arc length of the nearest point on that lane's
  centre line, from its first point;
- ``laneOffset``: the signed distance from that centre line, positive to the
  left of the driving direction.

Lane changes are counted with hysteresis: a vehicle changes lane only once
its centre is at least ``margin_m`` inside the new lane for ``min_frames``
frames in a row, so a vehicle driving on a marking does not change lanes
every frame. The recorded ``laneId`` switches at the frame where the centre
crossed into the new lane for good.

Declared lanes reach without end past their first and last points; lanes
inferred from the trajectories (:mod:`dtdata.dataset.lane_inference`) end a
little beyond where vehicles drove them, so a row elsewhere gets no lane.

Example:
    >>> import numpy as np
    >>> lanes = LaneMap([Lane(1, np.array([[0.0, 0.0], [100.0, 0.0]]), 3.5)], "declared")
    >>> lane, along, offset = lanes.locate(np.array([[10.0, 1.0]]))
    >>> int(lane[0]), float(along[0]), float(offset[0])
    (1, 10.0, 1.0)
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from dtdata.errors import RecipeError

__all__ = ["Lane", "LaneMap", "lanes_from_markings", "lane_sequence", "project_onto_line"]

#: Grey level of the reference picture at ground points (N, 2) in metres: (N,) values, NaN outside it.
PictureSampler = Callable[[np.ndarray], np.ndarray]

# Lines of more segments than this are projected through a k-d tree of their vertices.
_BRUTE_FORCE_SEGMENTS = 16
# Rows projected at a time (bounds the memory of the (rows, segments) arrays).
_PROJECT_CHUNK = 20_000


@dataclass(frozen=True)
class Lane:
    """One lane.

    Attributes:
        id: 1-based lane id as written to the tables.
        centerline: (M, 2) ground points in metres, M >= 2, ordered in the
            driving direction.
        width: Lane width in metres.
        reach: How far (m) beyond the centre line's first and last points a
            point still lies in the lane; infinite (the default) extends the
            first and last segments without end.
    """

    id: int
    centerline: np.ndarray
    width: float
    reach: float = math.inf

    def __post_init__(self) -> None:
        c = np.asarray(self.centerline, dtype=np.float64)
        if c.ndim != 2 or c.shape[1] != 2 or len(c) < 2:
            raise ValueError(f"lane {self.id}: centre line needs at least two [x, y] points")
        seg = np.hypot(*np.diff(c, axis=0).T)
        if np.any(seg <= 0):
            raise ValueError(f"lane {self.id}: centre line repeats a point")
        if not self.width > 0:
            raise ValueError(f"lane {self.id}: width must be positive, got {self.width}")
        if not self.reach >= 0:
            raise ValueError(f"lane {self.id}: reach must be zero or more, got {self.reach}")
        object.__setattr__(self, "centerline", c)

    @property
    def length(self) -> float:
        """Arc length of the centre line, m."""
        return float(np.hypot(*np.diff(self.centerline, axis=0).T).sum())

    @cached_property
    def _tree(self):  # noqa: ANN202 - scipy's cKDTree, built on first use
        from scipy.spatial import cKDTree

        return cKDTree(self.centerline)

    def project(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Nearest point on the centre line for each of ``xy`` (N, 2).

        Returns:
            ``along`` (arc length, m), ``offset`` (signed, left positive, m)
            and ``tangent`` (N, 2) unit direction of the lane there.
        """
        tree = self._tree if len(self.centerline) - 1 > _BRUTE_FORCE_SEGMENTS else None
        return project_onto_line(self.centerline, xy, tree)

    def contains_along(self, along: np.ndarray) -> np.ndarray:
        """Whether arc lengths ``along`` lie within the lane's ends and its reach."""
        a = np.asarray(along, dtype=np.float64)
        return (a >= -self.reach) & (a <= self.length + self.reach)


def project_onto_line(line: np.ndarray, xy: np.ndarray, tree=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # noqa: ANN001
    """Nearest point on a polyline (first and last segments extended without end).

    Args:
        line: (M, 2) points, M >= 2, no point repeated.
        xy: (N, 2) points to project.
        tree: A ``scipy.spatial.cKDTree`` of ``line``; with it, each point is
            tested against the segments next to its 4 nearest vertices
            instead of every segment (lines sampled densely along a road).

    Returns:
        ``along`` (arc length from the first point, m), ``offset`` (signed,
        left of the line's direction positive, m) and ``tangent`` (N, 2).
    """
    a, b = line[:-1], line[1:]
    d = b - a
    seg_len = np.hypot(d[:, 0], d[:, 1])
    start = np.r_[0.0, np.cumsum(seg_len)[:-1]]
    p = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    n_seg = len(a)
    along = np.empty(len(p))
    offset = np.empty(len(p))
    tangent = np.empty((len(p), 2))
    for c0 in range(0, len(p), _PROJECT_CHUNK):
        q = p[c0 : c0 + _PROJECT_CHUNK]
        if tree is None:
            cand = np.broadcast_to(np.arange(n_seg), (len(q), n_seg))
        else:
            _, near_v = tree.query(q, k=min(4, len(line)))
            near_v = np.asarray(near_v).reshape(len(q), -1)
            cand = np.clip(np.concatenate([near_v - 1, near_v], axis=1), 0, n_seg - 1)
        rel = q[:, None, :] - a[cand]
        t = (rel * d[cand]).sum(-1) / seg_len[cand] ** 2
        # The first and last segments extend beyond the ends, so points just
        # past the centre line's ends still get a sensible position.
        lo = np.where(cand == 0, -np.inf, 0.0)
        hi = np.where(cand == n_seg - 1, np.inf, 1.0)
        t = np.clip(t, lo, hi)
        near = a[cand] + t[..., None] * d[cand]
        dist = np.hypot(*(q[:, None, :] - near).transpose(2, 0, 1))
        j = np.argmin(dist, axis=1)
        rows = np.arange(len(q))
        k = cand[rows, j]
        tan = d[k] / seg_len[k, None]
        rel_k = q - near[rows, j]
        along[c0 : c0 + len(q)] = start[k] + t[rows, j] * seg_len[k]
        offset[c0 : c0 + len(q)] = tan[:, 0] * rel_k[:, 1] - tan[:, 1] * rel_k[:, 0]
        tangent[c0 : c0 + len(q)] = tan
    return along, offset, tangent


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
        within = np.stack([ln.contains_along(along[:, k]) for k, ln in enumerate(self.lanes)], 1)
        score = np.where((np.abs(offset) <= half[None]) & within, np.abs(offset), np.inf)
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
    spec,
    to_ground,
    xy: np.ndarray,
    vxy: np.ndarray,
    where: str = "lanes",
    picture: PictureSampler | None = None,
    track: np.ndarray | None = None,
) -> LaneMap:
    """The lanes of a recording: declared ones mapped to the ground, else inferred.

    Args:
        spec: A :class:`dtdata.recipe.LaneSpec` or None (infer).
        to_ground: Maps (N, 2) reference pixels to ground metres.
        xy, vxy: Ground positions and velocities of all rows, for inference.
        where: Field path for error messages.
        picture: Grey levels of the reference picture at ground points, for
            inference (see :func:`dtdata.dataset.lane_inference.infer_lanes`).
        track: Track id of each row (rows of a track in time order), for
            inference along curved roads.
    """
    if spec is None:
        from dtdata.dataset.lane_inference import infer_lanes

        return infer_lanes(xy, vxy, picture, track)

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
