"""Two-way highway traffic: IDM car following and MOBIL lane changes.

Positions are road coordinates (x along the road, y across it; the ``s`` and
``n`` of :mod:`dtdata.synth.shape` on a curved road). Each direction is
simulated along its own driving coordinate ``xi = d * x``
(``d = +1`` for traffic towards +x, ``-1`` towards -x) on a stretch that
reaches 150 m upstream and 60 m downstream of the part of the road that the
camera ever sees. Vehicles enter at the upstream end, spaced to give the
target density, and leave at the downstream end, so every vehicle enters
and leaves the view.

* Longitudinal: Intelligent Driver Model, integrated ballistically (constant
  acceleration within a sub-step), so positions, speeds and accelerations are
  exactly consistent.
* Lateral: MOBIL with keep-right bias and politeness, plus rare discretionary
  changes when they are safe. A change follows a quintic curve over 3 to 5 s
  (zero lateral speed and acceleration at both ends); during it the vehicle
  occupies both lanes, so vehicles in either lane keep their distance to it.
* Trucks and buses keep to the right-hand lane (two lanes per direction) or
  the two right-hand lanes (three or four).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from dtdata.synth.road import RoadLayout
from dtdata.synth.vehicles import CLASS_SHARE, CLASSES, HEAVY, VehicleSpec, sample_vehicle

UPSTREAM_MARGIN = 150.0
DOWNSTREAM_MARGIN = 60.0
LANE_CHANGE_SECONDS = (3.0, 5.0)
POLITENESS = 0.3
CHANGE_THRESHOLD = 0.2
KEEP_RIGHT_BIAS = 0.3
SAFE_DECEL = 2.0
DISCRETIONARY_CHANCE = 0.015
MIN_CHANGE_GAP = 3.0
MAX_DECEL = 9.0

_FLOAT_FIELDS = (
    "d",
    "xi",
    "v",
    "acc",
    "L",
    "W",
    "H",
    "v0",
    "T",
    "a",
    "b",
    "s0",
    "off",
    "t0",
    "tlc",
    "next_eval",
    "cooldown",
)
_INT_FIELDS = ("uid", "cls", "lane", "target", "max_lane")


def idm_acceleration(
    v: np.ndarray | float,
    v0: np.ndarray | float,
    T: np.ndarray | float,
    a: np.ndarray | float,
    b: np.ndarray | float,
    s0: np.ndarray | float,
    gap: np.ndarray | float,
    v_lead: np.ndarray | float,
) -> np.ndarray:
    """IDM acceleration; ``gap = inf`` means a free road ahead.

    Example:
        >>> float(idm_acceleration(20.0, 30.0, 1.5, 1.0, 2.0, 2.0, np.inf, 0.0)) > 0
        True
    """
    v = np.asarray(v, dtype=np.float64)
    free = 1.0 - (v / v0) ** 4
    s_star = s0 + np.maximum(0.0, v * T + v * (v - v_lead) / (2.0 * np.sqrt(np.multiply(a, b))))
    gap = np.asarray(gap, dtype=np.float64)
    finite = np.isfinite(gap)
    inter = np.where(finite, (s_star / np.maximum(np.where(finite, gap, 1.0), 0.01)) ** 2, 0.0)
    return np.maximum(a * (free - inter), -MAX_DECEL)


def lane_change_profile(tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Quintic smooth step of ``tau`` in [0, 1] and its first two derivatives."""
    t = np.clip(tau, 0.0, 1.0)
    s = t**3 * (10.0 - 15.0 * t + 6.0 * t * t)
    ds = 30.0 * t * t * (1.0 - t) ** 2
    dds = 60.0 * t * (1.0 - t) * (1.0 - 2.0 * t)
    return s, ds, dds


def cosine_lane_change(
    duration: float, fps: float = 30.0, seconds: float = 8.0, start: float = 3.0, speed: float = 25.0, shift: float = 3.5
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One vehicle's track through a lane change whose lateral acceleration is a cosine.

    The vehicle drives at ``speed`` (m/s) along x and moves ``shift`` m
    across in ``duration`` s from ``start`` s on (a smooth S), over a track
    of ``seconds`` s. Used to measure smoothing against an exact manoeuvre.

    Returns:
        Frames (N,), true positions (N, 2) and true lateral acceleration (N,).
    """
    t = np.arange(0, seconds, 1 / fps)
    u = np.clip((t - start) / duration, 0, 1)
    y = shift * (0.5 - 0.5 * np.cos(np.pi * u))
    ay = np.where((u > 0) & (u < 1), shift * 0.5 * (np.pi / duration) ** 2 * np.cos(np.pi * u), 0.0)
    return np.arange(len(t)), np.c_[speed * t, y], ay


@dataclass(frozen=True, eq=False)
class TrafficState:
    """All simulated vehicles at one instant (equal-length arrays).

    :meth:`TrafficSim.snapshot` gives them in road coordinates (x along the
    road, y across it), which are the world's on the straight road;
    :meth:`~dtdata.synth.shape.RoadShape.world_state` maps them to the world
    of a curved road.

    Attributes:
        time: Simulation time, s (0 at the first frame).
        uid: Internal vehicle ids (unique, increasing with entry).
        cls: Class indices into :data:`~dtdata.synth.vehicles.CLASSES`.
        x, y: Footprint centre, m.
        vx, vy: Velocity, m/s.
        ax, ay: Acceleration, m/s².
        heading: atan2(vy, vx) in radians.
        length, width, height: Box size, m.
        local_points: (n, 16, 3) box corners and top-face quads in vehicle axes.
        colours: (n, 4, 3) BGR: body, roof, quad A, quad B.
    """

    time: float
    uid: np.ndarray
    cls: np.ndarray
    x: np.ndarray
    y: np.ndarray
    vx: np.ndarray
    vy: np.ndarray
    ax: np.ndarray
    ay: np.ndarray
    heading: np.ndarray
    length: np.ndarray
    width: np.ndarray
    height: np.ndarray
    local_points: np.ndarray
    colours: np.ndarray

    def __len__(self) -> int:
        return int(self.uid.size)

    def world_points(self) -> np.ndarray:
        """(n, 16, 3) world coordinates of :attr:`local_points`."""
        c, s = np.cos(self.heading)[:, None], np.sin(self.heading)[:, None]
        lp = self.local_points
        out = np.empty_like(lp)
        out[..., 0] = self.x[:, None] + c * lp[..., 0] - s * lp[..., 1]
        out[..., 1] = self.y[:, None] + s * lp[..., 0] + c * lp[..., 1]
        out[..., 2] = lp[..., 2]
        return out


class TrafficSim:
    """A deterministic two-way traffic simulation.

    Args:
        road: Lane layout.
        density_per_km: Target vehicles per km and lane.
        x_visible: ``(x_min, x_max)`` of the road that the camera ever sees.
        dt: Integration step, s.
        warm_up: Seconds simulated before time 0 (the first frame).
        rng: Source of all randomness.
        red_light: Optional ``(x_stop, t_start, t_end)``: a stop line at
            ``x = x_stop`` m for traffic towards +x, red from ``t_start`` to
            ``t_end`` s (clip time). Vehicles that can still stop behind it
            (braking at most ``MAX_DECEL``) treat it as a standing obstacle.
        x_limits: Optional ``(x_min, x_max)`` that the simulated stretch
            (``x_visible`` with its margins) is cut to: a ring road's range
            of arc length, so that the stretch does not wrap onto itself.

    Example:
        >>> import numpy as np
        >>> road = RoadLayout(2, (0.0, 0.0), (0.0, 0.0))
        >>> sim = TrafficSim(road, 15.0, (-40.0, 40.0), 0.05, 5.0, np.random.default_rng(0))
        >>> sim.time, len(sim.snapshot()) > 0
        (0.0, True)
    """

    def __init__(
        self,
        road: RoadLayout,
        density_per_km: float,
        x_visible: tuple[float, float],
        dt: float,
        warm_up: float,
        rng: np.random.Generator,
        red_light: tuple[float, float, float] | None = None,
        x_limits: tuple[float, float] | None = None,
    ):
        self.road = road
        self.n_lanes = road.lanes_per_direction
        self.dt = float(dt)
        self.rng = rng
        self.red_light = red_light
        # Mixed speeds spread vehicles out a little; 0.9 brings the density back to target.
        self.mean_spacing = 0.9 * 1000.0 / density_per_km
        # Dense traffic drives slower and closer, as it does on real roads.
        crowd = float(np.clip((density_per_km - 15.0) / 15.0, 0.0, 1.0))
        self.speed_scale = 1.0 - 0.2 * crowd
        self.headway_scale = 1.0 - 0.15 * crowd
        lo, hi = x_visible
        self.xi_start = {1: lo - UPSTREAM_MARGIN, -1: -(hi + UPSTREAM_MARGIN)}
        self.xi_end = {1: hi + DOWNSTREAM_MARGIN, -1: -lo + DOWNSTREAM_MARGIN}
        if x_limits is not None:
            x_min, x_max = x_limits
            self.xi_start = {1: max(self.xi_start[1], x_min), -1: max(self.xi_start[-1], -x_max)}
            self.xi_end = {1: min(self.xi_end[1], x_max), -1: min(self.xi_end[-1], -x_min)}
        self._warm_steps = int(round(warm_up / self.dt))
        self._step = 0
        self._next_uid = 1
        self._a: dict[str, np.ndarray] = {k: np.zeros(0) for k in _FLOAT_FIELDS}
        self._a.update({k: np.zeros(0, dtype=np.int64) for k in _INT_FIELDS})
        self._local = np.zeros((0, 16, 3))
        self._colours = np.zeros((0, 4, 3))
        self._pending: dict[int, tuple[VehicleSpec, float]] = {}
        self._phantom: dict[int, tuple[float, float, float]] = {}
        self._class_weights = [self._lane_class_weights(j) for j in range(self.n_lanes)]
        self._fill()
        self._update_acc()
        self.run_steps(self._warm_steps)

    # ----------------------------------------------------------------- time
    @property
    def time(self) -> float:
        """Simulation time in seconds; 0 at the first frame."""
        return (self._step - self._warm_steps) * self.dt

    def run_steps(self, n: int) -> None:
        """Advance by ``n`` integration steps."""
        for _ in range(n):
            self._advance()

    # --------------------------------------------------------- vehicle mix
    def _heavy_lanes(self) -> int:
        return 1 if self.n_lanes == 2 else 2

    def _lane_class_weights(self, lane: int) -> np.ndarray:
        w = CLASS_SHARE.copy()
        heavy = list(HEAVY)
        n_heavy_lanes = self._heavy_lanes()
        if lane < n_heavy_lanes:
            w[heavy] *= self.n_lanes / n_heavy_lanes
        else:
            w[heavy] = 0.0
        return w / w.sum()

    def _draw(self, lane: int) -> tuple[VehicleSpec, float]:
        """The next vehicle for a lane and its front-to-front spacing to the one ahead."""
        cls = int(self.rng.choice(len(CLASSES), p=self._class_weights[lane]))
        spec = sample_vehicle(self.rng, cls)
        if self.speed_scale != 1.0 or self.headway_scale != 1.0:
            spec = replace(
                spec,
                desired_speed=spec.desired_speed * self.speed_scale,
                time_headway=spec.time_headway * self.headway_scale,
            )
        base = spec.length + spec.min_gap + 0.9 * spec.desired_speed * spec.time_headway
        spacing = base + float(self.rng.exponential(max(self.mean_spacing - base, 2.0)))
        return spec, spacing

    # -------------------------------------------------------------- arrays
    def _append(self, rows: list[tuple[VehicleSpec, int, int, float, float]]) -> None:
        if not rows:
            return
        t = self.time
        new: dict[str, list[float]] = {k: [] for k in (*_FLOAT_FIELDS, *_INT_FIELDS)}
        local, colours = [], []
        for spec, d, lane, xi, v in rows:
            vals = {
                "d": d,
                "xi": xi,
                "v": v,
                "acc": 0.0,
                "L": spec.length,
                "W": spec.width,
                "H": spec.height,
                "v0": spec.desired_speed,
                "T": spec.time_headway,
                "a": spec.max_accel,
                "b": spec.comfort_decel,
                "s0": spec.min_gap,
                "off": spec.lateral_offset,
                "t0": 0.0,
                "tlc": 1.0,
                "next_eval": t + float(self.rng.uniform(0.0, 1.0)),
                "cooldown": t + 2.0,
                "uid": self._next_uid,
                "cls": spec.cls,
                "lane": lane,
                "target": -1,
                "max_lane": self._heavy_lanes() - 1 if spec.cls in HEAVY else self.n_lanes - 1,
            }
            self._next_uid += 1
            for k, val in vals.items():
                new[k].append(val)
            local.append(spec.local_points())
            q = spec.quad_colours()
            colours.append(np.array([spec.body, spec.roof, q[0], q[1]]))
        for k in _FLOAT_FIELDS:
            self._a[k] = np.concatenate([self._a[k], np.asarray(new[k], dtype=np.float64)])
        for k in _INT_FIELDS:
            self._a[k] = np.concatenate([self._a[k], np.asarray(new[k], dtype=np.int64)])
        self._local = np.concatenate([self._local, np.array(local)])
        self._colours = np.concatenate([self._colours, np.array(colours)])

    def _keep(self, mask: np.ndarray) -> None:
        for k in self._a:
            self._a[k] = self._a[k][mask]
        self._local = self._local[mask]
        self._colours = self._colours[mask]

    def _lane_key(self, d: int, lane: int) -> int:
        return (self.n_lanes if d > 0 else 0) + lane

    def _lane_order(self) -> tuple[np.ndarray, np.ndarray]:
        """Vehicles sorted by lane key, then position (changers appear in both lanes)."""
        a = self._a
        base = np.where(a["d"] > 0, self.n_lanes, 0)
        ch = np.flatnonzero(a["target"] >= 0)
        veh = np.concatenate([np.arange(a["xi"].size), ch])
        key = np.concatenate([base + a["lane"], base[ch] + a["target"][ch]])
        order = np.lexsort((a["xi"][veh], key))
        return veh[order], key[order]

    # --------------------------------------------------------------- setup
    def _fill(self) -> None:
        rows = []
        for d in (1, -1):
            for lane in range(self.n_lanes):
                key = self._lane_key(d, lane)
                pos = self.xi_end[d] - float(self.rng.uniform(0.0, self.mean_spacing))
                front: tuple[float, float, VehicleSpec] | None = None
                last = (pos + self.mean_spacing, 30.0)
                while True:
                    spec, spacing = self._draw(lane)
                    v = spec.desired_speed
                    if front is not None:
                        fpos, fv, fspec = front
                        v = min(v, fv)
                        need = (
                            0.5 * (fspec.length + spec.length)
                            + spec.min_gap
                            + 1.2 * v * spec.time_headway
                        )
                        pos = min(pos, fpos - need)
                    if pos < self.xi_start[d]:
                        self._pending[key] = (spec, spacing)
                        break
                    rows.append((spec, d, lane, pos, v))
                    front = (pos, v, spec)
                    last = (pos, v)
                    pos -= spacing
                self._phantom[key] = (last[0], last[1], self.time)
        self._append(rows)

    # ---------------------------------------------------------------- step
    def _update_acc(self) -> None:
        a = self._a
        n = a["xi"].size
        gap = np.full(n, np.inf)
        v_lead = a["v"].copy()
        if n > 1:
            veh, key = self._lane_order()
            same = key[1:] == key[:-1]
            f, lead = veh[:-1][same], veh[1:][same]
            g = a["xi"][lead] - a["xi"][f] - 0.5 * (a["L"][lead] + a["L"][f])
            np.minimum.at(gap, f, g)
            hit = g <= gap[f]
            v_lead[f[hit]] = a["v"][lead[hit]]
        if self.red_light is not None and n:
            x_stop, t_on, t_off = self.red_light
            if t_on <= self.time < t_off:
                # The stop line is a standing leader for +x vehicles that can still stop.
                g = x_stop - a["xi"] - 0.5 * a["L"]
                can_stop = (a["d"] > 0) & (g > -0.5) & (g >= a["v"] ** 2 / (2.0 * MAX_DECEL) - 0.5)
                nearer = can_stop & (np.maximum(g, 0.01) < gap)
                gap = np.where(nearer, np.maximum(g, 0.01), gap)
                v_lead = np.where(nearer, 0.0, v_lead)
        a["acc"] = idm_acceleration(a["v"], a["v0"], a["T"], a["a"], a["b"], a["s0"], gap, v_lead)

    def _advance(self) -> None:
        a, dt = self._a, self.dt
        v, acc = a["v"], a["acc"]
        v_new = v + acc * dt
        stops = v_new < 0.0
        with np.errstate(divide="ignore", invalid="ignore"):
            dx = np.where(
                stops, -v * v / (2.0 * np.where(stops, acc, -1.0)), v * dt + 0.5 * acc * dt * dt
            )
        a["xi"] = a["xi"] + dx
        a["v"] = np.maximum(v_new, 0.0)
        self._step += 1
        t = self.time
        done = (a["target"] >= 0) & (t - a["t0"] >= a["tlc"] - 1e-9)
        if np.any(done):
            a["lane"][done] = a["target"][done]
            a["target"][done] = -1
            a["cooldown"][done] = t + 3.0
        end = np.where(a["d"] > 0, self.xi_end[1], self.xi_end[-1])
        gone = a["xi"] - 0.5 * a["L"] > end
        if np.any(gone):
            self._keep(~gone)
        spawned = self._spawn()
        self._update_acc()
        if self._decide_lane_changes() or spawned:
            self._update_acc()

    def _spawn(self) -> bool:
        a, t = self._a, self.time
        rear: dict[int, int] = {}
        if a["xi"].size:
            veh, key = self._lane_order()
            first = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
            rear = {int(key[i]): int(veh[i]) for i in first}
        rows = []
        for d in (1, -1):
            xs = self.xi_start[d]
            for lane in range(self.n_lanes):
                k = self._lane_key(d, lane)
                spec, spacing = self._pending[k]
                px, pv, pt = self._phantom[k]
                dist = px + pv * (t - pt) - xs
                gap, v_last = math.inf, spec.desired_speed
                if k in rear:
                    i = rear[k]
                    dist = min(dist, a["xi"][i] - xs)
                    gap = a["xi"][i] - xs - 0.5 * (a["L"][i] + spec.length)
                    v_last = float(a["v"][i])
                if dist < spacing:
                    continue
                v_sp = self._entry_speed(spec, gap, v_last)
                if v_sp is None:
                    continue
                rows.append((spec, d, lane, xs, v_sp))
                self._phantom[k] = (xs, v_sp, t)
                self._pending[k] = self._draw(lane)
        self._append(rows)
        return bool(rows)

    def _entry_speed(self, spec: VehicleSpec, gap: float, v_last: float) -> float | None:
        """The fastest entry speed, up to the desired one and the speed of the vehicle
        ahead, at which the new vehicle need not brake harder than 0.5 m/s²; None when
        that would be below 75 % of the first of those two."""
        v = spec.desired_speed if gap > 150.0 else min(spec.desired_speed, v_last)
        floor = 0.75 * v
        while v >= floor:
            acc = idm_acceleration(
                v,
                spec.desired_speed,
                spec.time_headway,
                spec.max_accel,
                spec.comfort_decel,
                spec.min_gap,
                gap,
                v_last,
            )
            if float(acc) >= -0.5:
                return float(v)
            v *= 0.97
        return None

    # --------------------------------------------------------- lane change
    def _neighbours(self, i: int, d: int, lane: int) -> tuple[int, int]:
        """Leader and follower of vehicle ``i`` among the occupants of a lane (-1: none)."""
        a = self._a
        occ = (a["d"] == d) & ((a["lane"] == lane) | (a["target"] == lane))
        occ[i] = False
        idx = np.flatnonzero(occ)
        if idx.size == 0:
            return -1, -1
        xi = a["xi"][idx]
        ahead = xi > a["xi"][i]
        lead = int(idx[ahead][np.argmin(xi[ahead])]) if np.any(ahead) else -1
        fol = int(idx[~ahead][np.argmax(xi[~ahead])]) if np.any(~ahead) else -1
        return lead, fol

    def _idm_of(self, i: int, lead: int) -> float:
        """Acceleration of vehicle ``i`` behind ``lead`` (-1: free road)."""
        a = self._a
        if lead < 0:
            gap, vl = math.inf, 0.0
        else:
            gap = a["xi"][lead] - a["xi"][i] - 0.5 * (a["L"][lead] + a["L"][i])
            vl = a["v"][lead]
        return float(
            idm_acceleration(
                a["v"][i], a["v0"][i], a["T"][i], a["a"][i], a["b"][i], a["s0"][i], gap, vl
            )
        )

    def _gap(self, rear: int, front: int) -> float:
        a = self._a
        if rear < 0 or front < 0:
            return math.inf
        return float(a["xi"][front] - a["xi"][rear] - 0.5 * (a["L"][front] + a["L"][rear]))

    def _decide_lane_changes(self) -> bool:
        a, t = self._a, self.time
        due = np.flatnonzero((a["next_eval"] <= t) & (a["target"] < 0) & (a["cooldown"] <= t))
        changed = False
        for i in due:
            i = int(i)
            a["next_eval"][i] = t + float(self.rng.uniform(0.8, 1.2))
            d, lane = int(a["d"][i]), int(a["lane"][i])
            options = [j for j in (lane - 1, lane + 1) if 0 <= j <= a["max_lane"][i]]
            if not options:
                continue
            a_now = float(a["acc"][i])
            lead, fol = self._neighbours(i, d, lane)
            gain_fol = self._idm_of(fol, lead) - float(a["acc"][fol]) if fol >= 0 else 0.0
            best: tuple[float, int] | None = None
            for j in options:
                new_lead, new_fol = self._neighbours(i, d, j)
                if min(self._gap(i, new_lead), self._gap(new_fol, i)) < MIN_CHANGE_GAP:
                    continue
                a_new = self._idm_of(i, new_lead)
                a_fol_new = self._idm_of(new_fol, i) if new_fol >= 0 else 0.0
                if a_new < -SAFE_DECEL or a_fol_new < -SAFE_DECEL:
                    continue
                a_fol_now = float(a["acc"][new_fol]) if new_fol >= 0 else 0.0
                score = a_new - a_now + POLITENESS * (a_fol_new - a_fol_now + gain_fol)
                score += KEEP_RIGHT_BIAS if j < lane else -KEEP_RIGHT_BIAS
                ok = score > CHANGE_THRESHOLD
                if not ok and a_new >= a_now - 0.3:
                    ok = bool(self.rng.random() < DISCRETIONARY_CHANCE)
                if ok and (best is None or score > best[0]):
                    best = (score, j)
            if best is not None:
                a["target"][i] = best[1]
                a["t0"][i] = t
                a["tlc"][i] = float(self.rng.uniform(*LANE_CHANGE_SECONDS))
                changed = True
        return changed

    # ------------------------------------------------------------ snapshot
    def snapshot(self) -> TrafficState:
        """The vehicles at the current time."""
        a, t = self._a, self.time
        d = a["d"]
        y_from = self.road.lane_centers(d, a["lane"]) + a["off"]
        changing = a["target"] >= 0
        y_to = np.where(
            changing, self.road.lane_centers(d, np.maximum(a["target"], 0)) + a["off"], y_from
        )
        s, ds, dds = lane_change_profile((t - a["t0"]) / a["tlc"])
        dy = y_to - y_from
        y = np.where(changing, y_from + dy * s, y_from)
        vy = np.where(changing, dy * ds / a["tlc"], 0.0) + 0.0
        ay = np.where(changing, dy * dds / a["tlc"] ** 2, 0.0) + 0.0
        vx = d * a["v"]
        return TrafficState(
            time=t,
            uid=a["uid"].copy(),
            cls=a["cls"].copy(),
            x=d * a["xi"],
            y=y,
            vx=vx,
            vy=vy,
            ax=d * a["acc"],
            ay=ay,
            heading=np.arctan2(vy, vx),
            length=a["L"].copy(),
            width=a["W"].copy(),
            height=a["H"].copy(),
            local_points=self._local.copy(),
            colours=self._colours.copy(),
        )
