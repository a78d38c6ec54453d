"""Geometry of the two-way road: lanes, markings and their corners.

Everything here is in road coordinates: x along the road, y across it (the
``s`` and ``n`` of :mod:`dtdata.synth.shape`, which bends them into a curve;
on the straight road they are the world x and y).

Cross-section (y across the road, metres; the centre line is y = 0):

* a median of half-width 1.5 m with a concrete barrier (|y| < 0.3 m);
* traffic towards +x drives on the y < 0 side, traffic towards -x on the
  y > 0 side (right-hand traffic), ``lanes_per_direction`` lanes of 3.5 m each;
* solid lines (0.2 m) at the median edges and at the outer lane edges,
  dashed lines (6 m dash, 12 m gap, 0.15 m) between lanes;
* 2.5 m paved shoulders, then the verge.

Lanes are numbered two ways. Within a direction, ``lane`` 0 is the
outermost (slow, right-hand) lane. ``laneIndex`` in the truth table numbers
all lanes 1 to ``2 * lanes_per_direction`` in order of increasing y: lane 1
is the outer +x lane, lane ``2N`` the outer -x lane.

Each outer edge line has one break (12 m, as at a lay-by entrance) so that
edge-line ends, like dash corners, can serve as ground control points. All
marking corners lie on whole millimetres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

LANE_WIDTH = 3.5
MEDIAN_HALF_WIDTH = 1.5
BARRIER_HALF_WIDTH = 0.3
SHOULDER_WIDTH = 2.5
SOLID_LINE_WIDTH = 0.2
DASH_LINE_WIDTH = 0.15
DASH_LENGTH = 6.0
DASH_GAP = 12.0
EDGE_BREAK_LENGTH = 12.0


@dataclass(frozen=True)
class Rect:
    """An axis-aligned rectangle on the ground, metres."""

    x0: float
    x1: float
    y0: float
    y1: float


def interval_coverage(v: np.ndarray, a: float, b: float, h: np.ndarray | float) -> np.ndarray:
    """The fraction of each pixel ``[v - h, v + h]`` that the interval ``[a, b]`` covers.

    Example:
        >>> interval_coverage(np.array([0.0, 1.0, 2.0]), 0.5, 10.0, 0.5).tolist()
        [0.0, 1.0, 1.0]
    """
    h = np.asarray(h, np.float64)
    return np.clip(np.minimum(b, v + h) - np.maximum(a, v - h), 0.0, 2.0 * h) / (2.0 * h)


@dataclass(frozen=True)
class MarkingLine:
    """One white line along the road, for drawing it where x is arc length.

    Attributes:
        y: Centre of the line across the road, m.
        width: Line width, m.
        dash_phase: For a dashed line, an x where a dash starts (dashes of
            ``DASH_LENGTH`` every ``DASH_LENGTH + DASH_GAP``); ``None`` for a solid line.
        gap: For a solid line with a break, the break's ``(x0, x1)``.
    """

    y: float
    width: float
    dash_phase: float | None = None
    gap: tuple[float, float] | None = None

    def painted(self, x: np.ndarray, hx: np.ndarray | float) -> np.ndarray:
        """The painted fraction of ``[x - hx, x + hx]`` along the line (exact for any ``hx > 0``)."""
        x = np.asarray(x, np.float64)
        if self.dash_phase is not None:
            period = DASH_LENGTH + DASH_GAP

            def paint_up_to(u: np.ndarray) -> np.ndarray:
                # Painted length between the start of a dash (u = phase) and u.
                k = np.floor((u - self.dash_phase) / period)
                return k * DASH_LENGTH + np.minimum(u - self.dash_phase - k * period, DASH_LENGTH)

            return np.clip(
                (paint_up_to(x + hx) - paint_up_to(x - hx)) / (2.0 * np.asarray(hx)), 0.0, 1.0
            )
        if self.gap is not None:
            return 1.0 - interval_coverage(x, self.gap[0], self.gap[1], hx)
        return np.ones_like(x)


@dataclass(frozen=True)
class RoadLayout:
    """The road: lane count, dash phases and edge-line breaks.

    Attributes:
        lanes_per_direction: Lanes each way.
        dash_phase: x where a dash starts, per direction (+x side, -x side).
        edge_breaks: x of the start of the break in the outer edge line, per
            side (y < 0 side, y > 0 side).

    Example:
        >>> road = RoadLayout(3, (0.0, 4.0), (-10.0, 20.0))
        >>> road.lane_center(+1, 0), road.lane_index(-10.0)
        (-10.25, 1)
    """

    lanes_per_direction: int
    dash_phase: tuple[float, float]
    edge_breaks: tuple[float, float]

    @classmethod
    def create(
        cls, lanes_per_direction: int, x_range: tuple[float, float], rng: np.random.Generator
    ) -> RoadLayout:
        """A road with random dash phases and an edge-line break on each side in the
        middle third of ``x_range`` (the part of the road in view)."""
        phases = tuple(round(float(rng.uniform(0.0, DASH_LENGTH + DASH_GAP)), 3) for _ in range(2))
        lo, hi = x_range
        third = (hi - lo) / 3.0
        a, b = lo + third, max(hi - third - EDGE_BREAK_LENGTH, lo + third)
        breaks = tuple(round(float(rng.uniform(a, b)), 3) for _ in range(2))
        return cls(lanes_per_direction, phases, breaks)  # type: ignore[arg-type]

    @property
    def lanes_half_width(self) -> float:
        """|y| of the outer lane edges."""
        return MEDIAN_HALF_WIDTH + self.lanes_per_direction * LANE_WIDTH

    @property
    def paved_half_width(self) -> float:
        """|y| of the outer edge of the paved shoulders."""
        return self.lanes_half_width + SHOULDER_WIDTH

    @property
    def num_lanes(self) -> int:
        """Lanes in both directions together."""
        return 2 * self.lanes_per_direction

    def lane_center(self, direction: int, lane: int) -> float:
        """y of the centre of ``lane`` (0 = outermost) for ``direction`` +1 or -1."""
        n = self.lanes_per_direction
        return -direction * (MEDIAN_HALF_WIDTH + (n - lane - 0.5) * LANE_WIDTH)

    def lane_centers(self, direction: np.ndarray, lane: np.ndarray) -> np.ndarray:
        """Vectorised :meth:`lane_center`."""
        n = self.lanes_per_direction
        return -direction * (MEDIAN_HALF_WIDTH + (n - lane - 0.5) * LANE_WIDTH)

    def lane_index(self, y: float | np.ndarray) -> np.ndarray | int:
        """``laneIndex`` (1 to 2N, increasing with y) of the lane containing ``y``."""
        n = self.lanes_per_direction
        yy = np.asarray(y, dtype=np.float64)
        lower = np.floor((yy + self.lanes_half_width) / LANE_WIDTH) + 1
        upper = n + np.floor((yy - MEDIAN_HALF_WIDTH) / LANE_WIDTH) + 1
        idx = np.where(yy < 0, np.clip(lower, 1, n), np.clip(upper, n + 1, 2 * n)).astype(np.int32)
        return int(idx) if idx.ndim == 0 else idx

    def _dashed_lines(self) -> list[tuple[float, float]]:
        """(y, phase) of each dashed line."""
        out = []
        for k in range(1, self.lanes_per_direction):
            y = round(MEDIAN_HALF_WIDTH + k * LANE_WIDTH, 3)
            out.append((-y, self.dash_phase[0]))
            out.append((y, self.dash_phase[1]))
        return out

    def marking_lines(self) -> list[MarkingLine]:
        """Every marking line over the whole length of the road: the median edges,
        the outer edge lines with their breaks, then the dashed lane lines."""
        lines = [MarkingLine(sign * MEDIAN_HALF_WIDTH, SOLID_LINE_WIDTH) for sign in (-1.0, 1.0)]
        for side, sign in enumerate((-1.0, 1.0)):
            b0 = self.edge_breaks[side]
            gap = (b0, b0 + EDGE_BREAK_LENGTH)
            lines.append(MarkingLine(sign * self.lanes_half_width, SOLID_LINE_WIDTH, gap=gap))
        for y, phase in self._dashed_lines():
            lines.append(MarkingLine(y, DASH_LINE_WIDTH, dash_phase=phase))
        return lines

    def markings(self, x_min: float, x_max: float) -> list[Rect]:
        """White marking rectangles that touch ``[x_min, x_max]``."""
        rects: list[Rect] = []
        sw, dw = SOLID_LINE_WIDTH / 2.0, DASH_LINE_WIDTH / 2.0
        for sign in (-1.0, 1.0):
            y = sign * MEDIAN_HALF_WIDTH
            rects.append(Rect(x_min, x_max, y - sw, y + sw))
        for side, sign in enumerate((-1.0, 1.0)):
            y = sign * self.lanes_half_width
            b0 = self.edge_breaks[side]
            b1 = b0 + EDGE_BREAK_LENGTH
            if x_min < b0:
                rects.append(Rect(x_min, min(b0, x_max), y - sw, y + sw))
            if x_max > b1:
                rects.append(Rect(max(b1, x_min), x_max, y - sw, y + sw))
        for y, x0, x1 in self._dashes(x_min, x_max):
            rects.append(Rect(x0, x1, y - dw, y + dw))
        return rects

    def _dashes(self, x_min: float, x_max: float) -> list[tuple[float, float, float]]:
        period = DASH_LENGTH + DASH_GAP
        out = []
        for y, phase in self._dashed_lines():
            j0 = math.floor((x_min - phase - DASH_LENGTH) / period)
            j1 = math.ceil((x_max - phase) / period)
            for j in range(j0, j1 + 1):
                x0 = round(phase + j * period, 3)
                x1 = round(x0 + DASH_LENGTH, 3)
                if x1 > x_min and x0 < x_max:
                    out.append((y, x0, x1))
        return out

    def marking_corners(self, x_min: float, x_max: float) -> np.ndarray:
        """Ground (x, y) of dash corners and edge-line-end corners within ``[x_min, x_max]``.

        Returns:
            An (N, 2) array; every coordinate is a whole number of millimetres.
        """
        pts: list[tuple[float, float]] = []
        dw, sw = DASH_LINE_WIDTH / 2.0, SOLID_LINE_WIDTH / 2.0
        for y, x0, x1 in self._dashes(x_min, x_max):
            for x in (x0, x1):
                for yy in (y - dw, y + dw):
                    pts.append((x, yy))
        for side, sign in enumerate((-1.0, 1.0)):
            y = sign * self.lanes_half_width
            b0 = self.edge_breaks[side]
            for x in (b0, b0 + EDGE_BREAK_LENGTH):
                for yy in (y - sw, y + sw):
                    pts.append((x, yy))
        arr = np.round(np.array(pts, dtype=np.float64), 3)
        keep = (arr[:, 0] >= x_min) & (arr[:, 0] <= x_max)
        return arr[keep]
