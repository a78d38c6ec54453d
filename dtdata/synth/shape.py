"""The shape of the road's centre line: straight along x, or a left-hand curve.

Road coordinates ``(s, n)``: ``s`` is arc length along the centre line and
``n`` the signed offset from it to the left (towards +y where the centre line
passes the world origin heading +x). On the straight road they are the world
``(x, y)``. The curved road's centre line is a circle of radius ``R``
centred at ``(0, R)``, through the origin heading +x and turning towards +y:

    W(s, n) = (rho sin(phi), R - rho cos(phi)),  rho = R - n,  phi = s / R

so a point at offset ``n`` runs on a circle of radius ``rho``. ``s`` is kept
in ``(-pi R, pi R)``: the road is a closed ring whose two ends meet at
``(0, 2 R)``, the far side of the circle.

A point moving in road coordinates with rates ``(ds, dn)`` and
``(dds, ddn)`` has the world velocity and acceleration

    v = (rho / R) ds t + dn l
    a = ((rho / R) dds - 2 dn ds / R) t + (ddn + rho (ds / R)^2) l

with ``t = (cos(phi), sin(phi))`` the direction of increasing ``s`` and
``l = (-sin(phi), cos(phi))`` its left normal, which points at the circle's
centre: ``rho (ds / R)^2`` is the centripetal term, ``-2 dn ds / R`` the
Coriolis term.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from dtdata.synth.road import LANE_WIDTH, RoadLayout
from dtdata.synth.traffic import TrafficState

#: The simulated stretch of a ring road stops this far (m of s) short of
#: each side of the seam at s = +-pi R, so vehicles leaving it and vehicles
#: entering it never overlap there.
SEAM_GAP = 15.0


@dataclass(frozen=True)
class RoadShape:
    """Map between road coordinates ``(s, n)`` and world ``(x, y)``.

    Attributes:
        radius: Radius of the centre line in metres; ``None`` for the
            straight road, where road and world coordinates are the same.

    Example:
        >>> shape = RoadShape(200.0)
        >>> x, y = shape.to_world(100.0 * math.pi, 0.0)  # a quarter round: heading +y
        >>> round(float(x), 9), round(float(y), 9)
        (200.0, 200.0)
        >>> s, n = shape.to_road(x - 5.0, y)  # 5 m to the left of it
        >>> round(float(s), 6), round(float(n), 6)
        (314.159265, 5.0)
    """

    radius: float | None = None

    @property
    def straight(self) -> bool:
        """True for the straight road."""
        return self.radius is None

    @property
    def s_limits(self) -> tuple[float, float] | None:
        """``(-pi R, pi R)``, the range of ``s`` on the curved road; ``None`` when straight."""
        if self.radius is None:
            return None
        return -math.pi * self.radius, math.pi * self.radius

    def to_world(
        self, s: np.ndarray | float, n: np.ndarray | float
    ) -> tuple[np.ndarray, np.ndarray]:
        """World ``(x, y)`` of road points ``(s, n)`` (arrays broadcast)."""
        s, n = np.asarray(s, np.float64), np.asarray(n, np.float64)
        if self.radius is None:
            return s, n
        R = self.radius
        rho, phi = R - n, s / R
        return rho * np.sin(phi), R - rho * np.cos(phi)

    def to_road(
        self, x: np.ndarray | float, y: np.ndarray | float
    ) -> tuple[np.ndarray, np.ndarray]:
        """Road ``(s, n)`` of world points, the inverse of :meth:`to_world`; ``s`` in ``(-pi R, pi R]``."""
        x, y = np.asarray(x, np.float64), np.asarray(y, np.float64)
        if self.radius is None:
            return x, y
        R = self.radius
        return R * np.arctan2(x, R - y), R - np.hypot(x, R - y)

    def tangent_angle(self, s: np.ndarray | float) -> np.ndarray:
        """Angle (radians, from +x) of the direction of increasing ``s`` at ``s``."""
        s = np.asarray(s, np.float64)
        return np.zeros_like(s) if self.radius is None else s / self.radius

    def velocity(
        self, s: np.ndarray, n: np.ndarray, ds: np.ndarray, dn: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """World velocity ``(vx, vy)`` of points at ``(s, n)`` moving at ``(ds, dn)``."""
        if self.radius is None:
            return np.asarray(ds, np.float64), np.asarray(dn, np.float64)
        R = self.radius
        phi = np.asarray(s, np.float64) / R
        c, si = np.cos(phi), np.sin(phi)
        along = (R - np.asarray(n, np.float64)) / R * ds
        return along * c - dn * si, along * si + dn * c

    def acceleration(
        self,
        s: np.ndarray,
        n: np.ndarray,
        ds: np.ndarray,
        dn: np.ndarray,
        dds: np.ndarray,
        ddn: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """World acceleration ``(ax, ay)`` of points at ``(s, n)`` with rates ``(ds, dn)``
        and second derivatives ``(dds, ddn)``: the chain rule with its centripetal and
        Coriolis terms (see the module docstring)."""
        if self.radius is None:
            return np.asarray(dds, np.float64), np.asarray(ddn, np.float64)
        R = self.radius
        phi = np.asarray(s, np.float64) / R
        c, si = np.cos(phi), np.sin(phi)
        k = (R - np.asarray(n, np.float64)) / R
        a_t = k * dds - 2.0 * dn * ds / R
        a_l = ddn + k * ds * ds / R
        return a_t * c - a_l * si, a_t * si + a_l * c

    def world_state(self, state: TrafficState) -> TrafficState:
        """A traffic snapshot in road coordinates (its x is s, its y is n) in world coordinates.

        Positions, velocities and accelerations are mapped exactly; the
        heading is the direction of the world velocity (of a standing
        vehicle, the road's direction it drives in). The straight road
        returns ``state`` itself.
        """
        if self.radius is None:
            return state
        x, y = self.to_world(state.x, state.y)
        vx, vy = self.velocity(state.x, state.y, state.vx, state.vy)
        ax, ay = self.acceleration(state.x, state.y, state.vx, state.vy, state.ax, state.ay)
        heading = np.arctan2(vy, vx)
        # A standing vehicle faces along the road: towards -s where its (zero) speed is -0.
        stands = (vx == 0.0) & (vy == 0.0)
        if np.any(stands):
            along = self.tangent_angle(state.x[stands]) + np.where(
                np.signbit(state.vx[stands]), math.pi, 0.0
            )
            heading[stands] = np.arctan2(np.sin(along), np.cos(along))
        return replace(state, x=x, y=y, vx=vx, vy=vy, ax=ax, ay=ay, heading=heading)

    def rect_clear(self, x0: float, x1: float, y0: float, y1: float, keep_out: float) -> bool:
        """Whether the world rectangle keeps more than ``keep_out`` from the centre line (|n| > keep_out)."""
        if self.radius is None:
            return min(abs(y0), abs(y1)) > keep_out and y0 * y1 > 0
        R = self.radius
        # Nearest and farthest points of the rectangle from the circle's centre (0, R).
        dx_near = max(x0, min(0.0, x1))
        dy_near = max(y0, min(R, y1)) - R
        near = math.hypot(dx_near, dy_near)
        far = math.hypot(max(abs(x0), abs(x1)), max(abs(y0 - R), abs(y1 - R)))
        return near > R + keep_out or far < R - keep_out


@dataclass(frozen=True, eq=False)
class TrueLane:
    """One lane of a synthetic scene, as a world polyline.

    Attributes:
        lane_index: ``laneIndex`` of the truth table (1 to 2N, increasing with n).
        direction: +1 for traffic towards +s, -1 towards -s.
        width: Lane width, m.
        centre_line: (M, 2) world ``(x, y)`` of the lane's centre, m, ordered
            in the driving direction.
    """

    lane_index: int
    direction: int
    width: float
    centre_line: np.ndarray


def true_lanes(
    lanes_per_direction: int,
    s_range: tuple[float, float],
    radius: float | None = None,
    step: float = 2.0,
) -> list[TrueLane]:
    """The true lanes of a synthetic scene as world polylines, to score lane inference against.

    Each lane's centre line is sampled at ``s = s0, s0 + step, ...`` up to
    ``s1`` (m of arc length along the road's centre line) at the lane
    centre's offset ``n``, mapped to world metres, and ordered in the lane's
    driving direction (lanes 1 to N run towards +s, lanes N+1 to 2N towards
    -s). The lane count and radius are in the truth table's
    ``dtdata.synth.road`` metadata (``lanes_per_direction``, ``radius_m``;
    no radius: the straight road, where s is x).

    Args:
        lanes_per_direction: Lanes each way, N.
        s_range: ``(s0, s1)`` with ``s0 < s1``; on a curved road within
            ``(-pi R, pi R)``.
        radius: Radius of the curved road's centre line, m; ``None`` for the straight road.
        step: Spacing of the samples along s, m.

    Returns:
        One :class:`TrueLane` per ``laneIndex``, 1 to 2N in order.

    Example:
        >>> lanes = true_lanes(2, (0.0, 10.0), radius=500.0)
        >>> [(ln.lane_index, ln.direction, ln.centre_line.shape) for ln in lanes]
        [(1, 1, (6, 2)), (2, 1, (6, 2)), (3, -1, (6, 2)), (4, -1, (6, 2))]
        >>> lanes[0].centre_line[0].tolist()  # s = 0: straight across the road from the origin
        [0.0, -6.75]
    """
    s0, s1 = (float(v) for v in s_range)
    if not s1 > s0 or step <= 0:
        raise ValueError(
            f"expected s0 < s1 and step > 0, got s_range {s_range!r} and step {step!r}"
        )
    shape = RoadShape(radius)
    s = s0 + step * np.arange(math.floor((s1 - s0) / step + 1e-9) + 1)
    road = RoadLayout(lanes_per_direction, (0.0, 0.0), (0.0, 0.0))
    out = []
    for k in range(1, road.num_lanes + 1):
        direction = 1 if k <= lanes_per_direction else -1
        lane = k - 1 if direction > 0 else road.num_lanes - k
        x, y = shape.to_world(s, np.full(s.shape, road.lane_center(direction, lane)))
        line = np.c_[x, y]
        out.append(TrueLane(k, direction, LANE_WIDTH, line if direction > 0 else line[::-1].copy()))
    return out
