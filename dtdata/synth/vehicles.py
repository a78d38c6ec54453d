"""Vehicle classes: sizes, colours, driving parameters and box geometry.

Classes and their numeric ids in ``gt.txt`` (MOTChallenge ``class`` column):
car = 1, van = 2, truck = 3, bus = 4, motorcycle = 5. The class mix is about
75 % cars, 10 % vans, 7 % trucks, 4 % buses and 4 % motorcycles.

A vehicle is drawn as a box (cuboid) along its heading, with a darker
windscreen stripe on the top face near the front. Local vehicle axes: x
forward, y left, z up, origin at the centre of the footprint on the road.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

CLASSES = ("car", "van", "truck", "bus", "motorcycle")
CLASS_SHARE = np.array([0.75, 0.10, 0.07, 0.04, 0.04])
MOT_CLASS_IDS = {"car": 1, "van": 2, "truck": 3, "bus": 4, "motorcycle": 5}
"""Numeric class written to gt.txt for each vehicle class."""
HEAVY = (CLASSES.index("truck"), CLASSES.index("bus"))

KMH = 1.0 / 3.6
GLASS = (48.0, 40.0, 36.0)

_CAR_PAINTS = np.array(
    [
        [240, 240, 240],  # white
        [190, 190, 195],  # silver
        [120, 120, 125],  # grey
        [32, 32, 34],  # black
        [110, 50, 20],  # dark blue
        [40, 40, 175],  # red
        [170, 110, 40],  # blue
        [60, 110, 60],  # green
        [150, 185, 200],  # beige
        [30, 140, 220],  # orange
    ],
    dtype=np.float64,
)
_CAR_PAINT_WEIGHTS = np.array([0.22, 0.17, 0.14, 0.17, 0.07, 0.08, 0.06, 0.03, 0.03, 0.03])
_TRUCK_CABS = np.array(
    [[235, 235, 235], [40, 40, 170], [150, 90, 30], [40, 130, 210], [60, 60, 60]], np.float64
)
_BUS_PAINTS = np.array([[235, 235, 235], [40, 200, 230], [40, 40, 170], [160, 120, 40]], np.float64)


@dataclass(frozen=True)
class VehicleSpec:
    """One vehicle's fixed properties.

    Attributes:
        cls: Index into :data:`CLASSES`.
        length: Box length, m.
        width: Box width, m.
        height: Box height, m.
        body: BGR colour of the sides.
        roof: BGR colour of the top face.
        desired_speed: IDM desired speed, m/s.
        time_headway: IDM safe time headway, s.
        max_accel: IDM maximum acceleration, m/s².
        comfort_decel: IDM comfortable deceleration, m/s².
        min_gap: IDM jam distance, m.
        lateral_offset: Constant offset from the lane centre, m.
    """

    cls: int
    length: float
    width: float
    height: float
    body: tuple[float, float, float]
    roof: tuple[float, float, float]
    desired_speed: float
    time_headway: float
    max_accel: float
    comfort_decel: float
    min_gap: float
    lateral_offset: float

    @property
    def name(self) -> str:
        """The class name."""
        return CLASSES[self.cls]

    def local_points(self) -> np.ndarray:
        """(16, 3) points: box corners 0-7 (bottom 0-3, top 4-7) then two top quads."""
        L, W, H = self.length / 2.0, self.width / 2.0, self.height
        corners = [(L, W), (L, -W), (-L, -W), (-L, W)]
        pts = [(x, y, 0.0) for x, y in corners] + [(x, y, H) for x, y in corners]
        for x0, x1, half in _quads(self.cls, self.length, self.width):
            pts += [(x1, half, H), (x1, -half, H), (x0, -half, H), (x0, half, H)]
        return np.array(pts, dtype=np.float64)

    def quad_colours(self) -> np.ndarray:
        """(2, 3) BGR colours of the two top-face quads."""
        name = self.name
        roof = np.array(self.roof)
        if name == "truck":
            return np.array([self.body, GLASS])
        if name == "van":
            return np.array([GLASS, roof * 0.92])
        if name == "bus":
            return np.array([GLASS, np.minimum(roof * 0.8 + 30, 255)])
        if name == "motorcycle":
            return np.array([(30.0, 30.0, 34.0), GLASS])
        return np.array([GLASS, GLASS])


def _quads(cls: int, length: float, width: float) -> list[tuple[float, float, float]]:
    """Two top-face quads per class as (x0, x1, half-width), x forward."""
    L = length
    name = CLASSES[cls]
    if name == "car":
        return [(0.12 * L, 0.28 * L, 0.42 * width), (-0.40 * L, -0.31 * L, 0.40 * width)]
    if name == "van":
        return [(0.30 * L, 0.42 * L, 0.44 * width), (-0.45 * L, 0.25 * L, 0.44 * width)]
    if name == "truck":
        cab = min(2.3, 0.3 * L)
        return [(L / 2 - cab, L / 2, 0.5 * width), (L / 2 - 0.55, L / 2 - 0.15, 0.46 * width)]
    if name == "bus":
        return [(L / 2 - 1.1, L / 2 - 0.3, 0.45 * width), (-0.1 * L, 0.12 * L, 0.3 * width)]
    return [(-0.18 * L, 0.08 * L, 0.42 * width), (0.22 * L, 0.34 * L, 0.35 * width)]


def _paint(
    rng: np.random.Generator, palette: np.ndarray, weights: np.ndarray | None = None
) -> np.ndarray:
    k = rng.choice(len(palette), p=weights)
    return np.clip(palette[k] * rng.uniform(0.9, 1.08) + rng.normal(0, 4, 3), 0, 255)


def sample_vehicle(rng: np.random.Generator, cls: int) -> VehicleSpec:
    """Draw the size, colour and driver of a vehicle of class index ``cls``.

    Example:
        >>> import numpy as np
        >>> v = sample_vehicle(np.random.default_rng(1), CLASSES.index("truck"))
        >>> 10.0 <= v.length <= 16.0, v.name
        (True, 'truck')
    """
    name = CLASSES[cls]
    u = rng.uniform
    if name == "car":
        length = float(np.clip(rng.normal(4.5, 0.3), 3.7, 5.2))
        width = float(np.clip(rng.normal(1.8, 0.07), 1.65, 1.95))
        height = float(np.clip(rng.normal(1.5, 0.08), 1.35, 1.7))
        body = _paint(rng, _CAR_PAINTS, _CAR_PAINT_WEIGHTS)
        roof = body
        v0, T, a = u(85, 128), u(1.0, 1.6), u(1.2, 1.8)
    elif name == "van":
        length, width, height = u(4.9, 5.6), u(1.95, 2.05), u(2.0, 2.5)
        body = _paint(rng, _CAR_PAINTS[:3], np.array([0.7, 0.2, 0.1]))
        roof = body
        v0, T, a = u(80, 115), u(1.2, 1.6), u(1.0, 1.4)
    elif name == "truck":
        length, width, height = u(10.0, 16.0), u(2.45, 2.55), u(3.2, 3.9)
        body = _paint(rng, _TRUCK_CABS)
        roof = np.clip(np.array([215.0, 215.0, 212.0]) * u(0.85, 1.05), 0, 255)
        v0, T, a = u(70, 90), u(1.4, 1.8), u(0.6, 0.9)
    elif name == "bus":
        length, width, height = u(11.5, 13.0), u(2.5, 2.55), u(3.0, 3.4)
        body = _paint(rng, _BUS_PAINTS)
        roof = np.clip(body * 0.3 + 170.0, 0, 255)
        v0, T, a = u(80, 100), u(1.3, 1.7), u(0.8, 1.1)
    else:
        length, width, height = u(1.9, 2.3), u(0.7, 0.9), u(1.2, 1.4)
        body = _paint(rng, _CAR_PAINTS[[3, 5, 6, 2]])
        roof = body
        v0, T, a = u(90, 128), u(0.9, 1.4), u(1.8, 2.5)
    heavy = cls in HEAVY
    offset = 0.0 if heavy else float(u(-0.2, 0.2))
    return VehicleSpec(
        cls=cls,
        length=float(length),
        width=float(width),
        height=float(height),
        body=tuple(float(c) for c in body),  # type: ignore[arg-type]
        roof=tuple(float(c) for c in roof),  # type: ignore[arg-type]
        desired_speed=float(v0) * KMH,
        time_headway=float(T),
        max_accel=float(a),
        comfort_decel=2.0,
        min_gap=2.0,
        lateral_offset=offset,
    )
