"""Synthetic training scenes for the learned detector: vehicles drawn in 3-D with cast shadows.

:func:`render_scene` draws one square crop of a road scene seen from a
drone, with exact oriented boxes of every vehicle's footprint. It is a
training-data generator, independent of the flight renderer of
:mod:`dtdata.synth`, and varies what changes between real sites:

- ground: asphalt, concrete, grass, dirt and paving, with noise at several
  scales, patches and stains; roads in any direction with lane lines,
  edge lines, stop lines and crossings; parking rows with bay lines;
- things that look like vehicles and are not: building roofs with roof
  units, trees and their shadows, road arrows and painted blocks,
  containers of the wrong size;
- vehicles: car, van, truck, bus and motorcycle, with the sizes of
  :mod:`dtdata.vehicles`, paints from white to black, windows, sunroofs and
  roof loads; their sides appear as a camera away from the nadir sees them
  (the roof displaced from the footprint), and each casts a shadow from a sun
  at any azimuth and elevation, hard or soft;
- placement: driving in lanes, queued nose to tail, parked in rows, and
  scattered.

Style families (:data:`STYLES`) pick the ground and light. ``snow``
(:data:`HELD_OUT_STYLE`) is kept out of the default model's training, so
that adapting a model to a site it never saw can be measured on it.

Boxes are footprints on the ground, ``cx, cy, length, width, angle`` in
crop pixels (the convention of :class:`dtdata.types.Detections`), and
classes index :data:`CLASSES`.

Example:
    >>> import numpy as np
    >>> img, boxes, classes = render_scene(np.random.default_rng(0), 128, car_px=24.0)
    >>> img.shape, boxes.shape[1]
    ((128, 128, 3), 5)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from dtdata.vehicles import VEHICLE_DIMS_M

__all__ = ["CLASSES", "STYLES", "HELD_OUT_STYLE", "render_scene"]

#: Vehicle classes of the learned detector, in model channel order.
CLASSES = ("car", "van", "truck", "bus", "motorcycle")
#: Style families drawn for the default model.
STYLES = ("asphalt", "concrete", "rural", "urban", "parking")
#: The style family kept out of the default model's training.
HELD_OUT_STYLE = "snow"

#: Length, width and height ranges in metres, and the share of each class.
_SIZES = {
    "car": ((3.8, 5.0), (1.65, 1.95), (1.35, 1.6), 0.70),
    "van": ((4.8, 6.2), (1.9, 2.1), (1.9, 2.6), 0.10),
    "truck": ((6.5, 12.0), (2.3, 2.55), (2.8, 3.6), 0.08),
    "bus": ((10.0, 13.0), (2.45, 2.55), (2.9, 3.3), 0.06),
    "motorcycle": ((1.8, 2.3), (0.7, 0.9), (1.1, 1.4), 0.06),
}
_CAR_LENGTH_M = VEHICLE_DIMS_M["car"][0]


@dataclass
class _Light:
    sun: np.ndarray  # unit vector on the ground the shadows fall along
    shadow_len: float  # shadow length per px of height
    shadow_dark: float  # 0-1, how much a shadow darkens
    soft: float  # blur sigma of shadows in px
    lean: np.ndarray  # roof displacement per px of height (perspective)


def _noise(rng: np.random.Generator, size: int, scales: tuple[int, ...], amps: tuple[float, ...]) -> np.ndarray:
    out = np.zeros((size, size), np.float32)
    for s, a in zip(scales, amps, strict=True):
        n = max(2, size // s)
        small = rng.standard_normal((n, n)).astype(np.float32)
        out += a * cv2.resize(small, (size, size), interpolation=cv2.INTER_CUBIC)
    return out


def _rect(c: np.ndarray, length: float, width: float, u: np.ndarray) -> np.ndarray:
    """Corners (4, 2) of a rectangle with centre c and long axis u."""
    v = np.array([-u[1], u[0]])
    hl, hw = length / 2, width / 2
    return np.array([c + hl * u + hw * v, c - hl * u + hw * v, c - hl * u - hw * v, c + hl * u - hw * v])


def _fill(img: np.ndarray, poly: np.ndarray, colour: tuple[float, float, float] | np.ndarray) -> None:
    pts = np.round(np.asarray(poly, np.float64) * 16).astype(np.int32)
    cv2.fillPoly(img, [pts], tuple(float(x) for x in colour), lineType=cv2.LINE_AA, shift=4)


def _hull(*polys: np.ndarray) -> np.ndarray:
    return cv2.convexHull(np.concatenate(polys).astype(np.float32)).reshape(-1, 2)


def _paint(rng: np.random.Generator, style: str) -> np.ndarray:
    r = rng.random()
    if r < 0.32:
        base = rng.uniform(215, 250)
        c = np.array([base, base, base]) + rng.uniform(-8, 8, 3)
    elif r < 0.50:
        c = np.full(3, rng.uniform(15, 45)) + rng.uniform(-5, 5, 3)
    elif r < 0.72:
        c = np.full(3, rng.uniform(110, 185)) + rng.uniform(-8, 8, 3)
    else:
        hsv = np.uint8([[[rng.integers(0, 180), rng.integers(90, 255), rng.integers(70, 230)]]])
        c = cv2.cvtColor(hsv, cv2.COLOR_HSV2BGR)[0, 0].astype(float)
    return np.clip(c, 0, 255)


def _ground(rng: np.random.Generator, size: int, style: str) -> tuple[np.ndarray, np.ndarray]:
    """The ground picture and a mask of where vehicles may stand (roads and lots)."""
    if style == "snow":
        base = np.array([235, 238, 240.0]) + rng.uniform(-10, 5, 3)
    elif style == "rural":
        base = np.array(rng.choice([[60, 120, 95], [70, 110, 130], [85, 140, 150], [50, 95, 80]])) + rng.uniform(-15, 15, 3)
    elif style == "concrete":
        base = np.full(3, rng.uniform(150, 200)) + rng.uniform(-8, 8, 3)
    elif style == "urban":
        base = np.array(rng.choice([[120, 125, 130], [90, 110, 100], [140, 150, 160]])) + rng.uniform(-15, 15, 3)
    else:
        base = np.array(rng.choice([[70, 115, 90], [80, 125, 140], [110, 120, 125]])) + rng.uniform(-15, 15, 3)
    tex = _noise(rng, size, (4, 16, 64), (4.0, 8.0, 12.0))
    img = np.clip(base[None, None, :] + tex[..., None] * rng.uniform(0.5, 1.5, 3), 0, 255).astype(np.float32)
    return img, np.zeros((size, size), np.uint8)


def _road(rng: np.random.Generator, img: np.ndarray, allowed: np.ndarray, px_m: float, style: str) -> list[tuple]:
    """Draw a road band across the crop; return its lanes as (centre point, direction, lane width px)."""
    size = img.shape[0]
    ang = rng.uniform(0, math.pi)
    u = np.array([math.cos(ang), math.sin(ang)])
    v = np.array([-u[1], u[0]])
    lanes = int(rng.integers(1, 5))
    lane_w = rng.uniform(3.0, 3.8) * px_m
    width = lanes * lane_w + rng.uniform(0.5, 2.0) * px_m
    c = np.array([size / 2, size / 2]) + v * rng.uniform(-0.4, 0.4) * size
    span = 3 * size
    poly = _rect(c, span, width, u)
    if style == "snow":
        tone = np.full(3, rng.uniform(120, 190))
    elif style == "concrete":
        tone = np.full(3, rng.uniform(130, 175))
    else:
        tone = np.full(3, rng.uniform(55, 115)) + rng.uniform(-6, 6, 3)
    road = np.zeros(img.shape[:2], np.uint8)
    _fill(road, poly, (255, 255, 255))
    tex = _noise(rng, size, (3, 12, 48), (3.0, 5.0, 8.0))
    m = road[..., None] / 255.0
    img[:] = img * (1 - m) + np.clip(tone + tex[..., None], 0, 255) * m
    allowed |= road
    # Markings: edge lines, dashed lane lines, sometimes a stop line and a crossing.
    line = np.array(rng.choice([[235, 235, 235], [40, 190, 230]] if rng.random() < 0.3 else [[235, 235, 235]]), float)
    lw = max(0.15 * px_m, 0.8)
    left = c - v * (lanes * lane_w / 2)
    for k in range(lanes + 1):
        p = left + v * k * lane_w
        if k in (0, lanes):
            _fill(img, _rect(p, span, lw, u), line * rng.uniform(0.8, 1.0))
            continue
        dash, gap = rng.uniform(3, 6) * px_m, rng.uniform(3, 9) * px_m
        t = -span / 2 + rng.uniform(0, dash + gap)
        while t < span / 2:
            _fill(img, _rect(p + u * t, dash, lw, u), line * rng.uniform(0.75, 1.0))
            t += dash + gap
    if rng.random() < 0.35:
        t = rng.uniform(-0.3, 0.3) * size
        _fill(img, _rect(c + u * t, 0.4 * px_m, lanes * lane_w, v), line)
        if rng.random() < 0.6:
            for k in range(int(lanes * lane_w / (1.0 * px_m))):
                p = left + v * (k + 0.5) * 1.0 * px_m + u * (t + 3 * px_m)
                _fill(img, _rect(p, 3.0 * px_m, 0.5 * px_m, u), line)
    if rng.random() < 0.3:  # arrows and painted blocks: vehicle-sized, not vehicles
        for _ in range(int(rng.integers(1, 4))):
            p = left + v * (int(rng.integers(0, lanes)) + 0.5) * lane_w + u * rng.uniform(-0.5, 0.5) * size
            _fill(img, _rect(p, rng.uniform(2, 5) * px_m, 0.35 * px_m, u), line)
            _fill(img, _rect(p + u * 1.5 * px_m, 1.0 * px_m, 1.0 * px_m, u), line)
    return [(left + v * (k + 0.5) * lane_w, u if k % 2 or lanes == 1 else -u, lane_w) for k in range(lanes)]


def _parking(rng: np.random.Generator, img: np.ndarray, allowed: np.ndarray, px_m: float, style: str) -> list[tuple]:
    """A parking row with bay lines; return its bays as (centre, direction, bay width px)."""
    size = img.shape[0]
    ang = rng.uniform(0, math.pi)
    u = np.array([math.cos(ang), math.sin(ang)])
    v = np.array([-u[1], u[0]])
    depth = rng.uniform(4.8, 5.5) * px_m
    bay = rng.uniform(2.3, 2.8) * px_m
    c = np.array([size / 2, size / 2]) + v * rng.uniform(-0.35, 0.35) * size
    tone = np.full(3, rng.uniform(60, 160)) + rng.uniform(-5, 5, 3)
    rows = int(rng.integers(1, 3))
    bays = []
    for r in range(rows):
        rc = c + v * r * depth
        area = np.zeros(img.shape[:2], np.uint8)
        _fill(area, _rect(rc, 3 * size, depth, u), (255, 255, 255))
        m = area[..., None] / 255.0
        img[:] = img * (1 - m) + np.clip(tone + _noise(rng, size, (4, 16), (3.0, 5.0))[..., None], 0, 255) * m
        allowed |= area
        lw = max(0.12 * px_m, 0.7)
        line = np.array([230.0, 230, 230]) if rng.random() < 0.8 else np.array([200.0, 120, 40])
        n = int(2 * size / bay) + 2
        for k in range(-n, n):
            p = rc + u * k * bay
            _fill(img, _rect(p, depth, lw, v), line)
            bays.append((p + u * bay / 2, v if rng.random() < 0.5 else -v, bay))
    return bays


def _vehicle_dims(rng: np.random.Generator, cls: str, px_m: float) -> tuple[float, float, float]:
    (l0, l1), (w0, w1), (h0, h1), _ = _SIZES[cls]
    return rng.uniform(l0, l1) * px_m, rng.uniform(w0, w1) * px_m, rng.uniform(h0, h1) * px_m


def _shadow(canvas_dark: np.ndarray, foot: np.ndarray, h: float, light: _Light) -> None:
    off = light.sun * h * light.shadow_len
    _fill(canvas_dark, _hull(foot, foot + off), (1.0,))


def _draw_vehicle(
    rng: np.random.Generator, img: np.ndarray, cls: str, c: np.ndarray, u: np.ndarray,
    length: float, width: float, h: float, light: _Light, style: str,
) -> None:  # fmt: skip
    paint = _paint(rng, style)
    side = paint * rng.uniform(0.55, 0.8)
    glass = np.full(3, rng.uniform(15, 60)) + rng.uniform(-5, 10, 3)
    lean = light.lean
    if cls == "motorcycle":
        body = _rect(c + lean * h * 0.5, length, width * 0.7, u)
        _fill(img, body, paint)
        _fill(img, _rect(c + lean * h - u * length * 0.05, width * 0.8, width * 0.8, u), glass * 2.0)
        return
    mid = c + lean * h * 0.55
    top = c + lean * h
    # Lower body: the hull of the footprint and the body's top outline, in shade.
    _fill(img, _hull(_rect(c, length * 0.98, width * 0.96, u), _rect(mid, length, width, u)), side)
    if cls in ("car",):
        _fill(img, _rect(mid, length * 0.97, width * 0.95, u), paint)  # bonnet and boot
        cab_c = top - u * length * rng.uniform(0.0, 0.08)
        cab_l, cab_w = length * rng.uniform(0.45, 0.6), width * rng.uniform(0.78, 0.9)
        _fill(img, _hull(_rect(mid - u * length * 0.04, cab_l * 1.15, width * 0.92, u), _rect(cab_c, cab_l, cab_w, u)), glass)
        roof_l = cab_l * rng.uniform(0.55, 0.75)
        roof = _rect(cab_c - u * cab_l * 0.05, roof_l, cab_w * 0.92, u)
        _fill(img, roof, paint * rng.uniform(0.92, 1.05))
        if rng.random() < 0.2:
            _fill(img, _rect(cab_c + u * roof_l * 0.15, roof_l * 0.35, cab_w * 0.5, u), glass)
        if rng.random() < 0.08:
            _fill(img, _rect(cab_c, roof_l * 0.8, cab_w * 0.45, u), np.full(3, rng.uniform(20, 200)))
    elif cls == "van":
        _fill(img, _rect(top - u * length * 0.05, length * 0.88, width * 0.94, u), paint)
        _fill(img, _rect(top + u * length * 0.39, length * 0.1, width * 0.9, u), glass)
        if rng.random() < 0.3:
            for k in range(3):
                _fill(img, _rect(top - u * length * (0.3 - 0.15 * k), length * 0.06, width * 0.7, u), paint * 0.8)
    elif cls == "truck":
        cab = rng.uniform(0.16, 0.24)
        box_colour = np.array([235.0, 235, 235]) if rng.random() < 0.5 else _paint(rng, style)
        _fill(img, _rect(top - u * length * cab / 2, length * (1 - cab) * 0.97, width * 0.98, u), box_colour)
        _fill(img, _rect(mid + u * length * (0.5 - cab / 2), length * cab, width * 0.95, u), paint)
        _fill(img, _rect(mid + u * length * (0.5 - cab * 0.25), length * cab * 0.3, width * 0.85, u), glass)
    elif cls == "bus":
        _fill(img, _rect(top, length * 0.98, width * 0.95, u), paint)
        for _k in range(int(rng.integers(1, 4))):
            _fill(img, _rect(top + u * length * rng.uniform(-0.35, 0.35), length * 0.1, width * 0.55, u), paint * 0.75)
        _fill(img, _rect(top + u * length * 0.47, length * 0.05, width * 0.85, u), glass)
    if style == "snow" and rng.random() < 0.5:
        _fill(img, _rect(top, length * 0.5, width * 0.7, u), np.full(3, 245.0))


def _distractors(rng: np.random.Generator, img: np.ndarray, allowed: np.ndarray, px_m: float, light: _Light, dark: np.ndarray) -> None:
    size = img.shape[0]
    free = allowed == 0
    for _ in range(int(rng.integers(0, 4))):  # building roofs with roof units
        c = rng.uniform(0, size, 2)
        if not free[int(c[1]) % size, int(c[0]) % size]:
            continue
        u = np.array([1.0, 0.0]) if rng.random() < 0.5 else np.array([math.cos(a := rng.uniform(0, math.pi)), math.sin(a)])
        L, W = rng.uniform(12, 40) * px_m, rng.uniform(10, 25) * px_m
        roof = _rect(c, L, W, u)
        _shadow(dark, roof, rng.uniform(5, 20) * px_m, light)
        tone = np.full(3, rng.uniform(80, 220)) + rng.uniform(-20, 20, 3)
        _fill(img, roof, tone)
        for _k in range(int(rng.integers(0, 6))):
            p = c + (rng.uniform(-0.4, 0.4) * L) * u + rng.uniform(-0.4, 0.4) * W * np.array([-u[1], u[0]])
            _fill(img, _rect(p, rng.uniform(1, 4) * px_m, rng.uniform(1, 2.5) * px_m, u), np.full(3, rng.uniform(150, 250)))
    for _ in range(int(rng.integers(0, 8))):  # trees
        c = rng.uniform(0, size, 2)
        if not free[int(c[1]) % size, int(c[0]) % size]:
            continue
        r = rng.uniform(1.5, 4.5) * px_m
        mask = np.zeros(img.shape[:2], np.uint8)
        cv2.circle(mask, (int(c[0] + light.sun[0] * r * 2), int(c[1] + light.sun[1] * r * 2)), int(r), 255, -1)
        dark[:] = np.maximum(dark, mask / 255.0)
        colour = np.array([30, 90, 50.0]) + rng.uniform(-20, 30, 3)
        if rng.random() < 0.2:
            colour = np.array([40, 60, 150.0]) + rng.uniform(-20, 30, 3)  # autumn
        for _k in range(6):
            p = c + rng.normal(0, r * 0.35, 2)
            cv2.circle(img, (int(p[0]), int(p[1])), max(1, int(r * rng.uniform(0.4, 0.7))), tuple(float(x) for x in colour * rng.uniform(0.7, 1.2)), -1, cv2.LINE_AA)
    if rng.random() < 0.25:  # a container: box-like, but not a road vehicle
        c = rng.uniform(0, size, 2)
        if free[int(c[1]) % size, int(c[0]) % size]:
            a = rng.uniform(0, math.pi)
            u = np.array([math.cos(a), math.sin(a)])
            _fill(img, _rect(c, 6.1 * px_m, 2.44 * px_m, u), _paint(rng, "asphalt"))


def render_scene(
    rng: np.random.Generator, size: int, car_px: float, style: str | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One synthetic crop: image (BGR uint8), footprints (N, 5) and class indices (N,).

    Args:
        rng: The random generator (a crop is fixed by its state).
        size: Side of the square crop in pixels.
        car_px: Length in pixels of a 4.5 m car (sets the ground sampling distance).
        style: One of :data:`STYLES` or :data:`HELD_OUT_STYLE`; random among
            :data:`STYLES` when None.
    """
    if style is None:
        style = str(rng.choice(STYLES))
    if style not in (*STYLES, HELD_OUT_STYLE):
        raise ValueError(f"unknown scene style {style!r}; expected one of: {', '.join((*STYLES, HELD_OUT_STYLE))}")
    px_m = car_px / _CAR_LENGTH_M
    img, allowed = _ground(rng, size, style)
    slots: list[tuple] = []
    n_roads = 1 if rng.random() < 0.7 else 2
    for _ in range(n_roads):
        slots += [("lane", *s) for s in _road(rng, img, allowed, px_m, style)]
    if style in ("parking", "urban") or rng.random() < 0.3:
        slots += [("bay", *s) for s in _parking(rng, img, allowed, px_m, style)]
    elev = math.radians(rng.uniform(25, 80))
    sun_az = rng.uniform(0, 2 * math.pi)
    lean_az = rng.uniform(0, 2 * math.pi)
    lean_mag = 0.0 if rng.random() < 0.25 else rng.uniform(0, 0.45)
    light = _Light(
        sun=np.array([math.cos(sun_az), math.sin(sun_az)]),
        shadow_len=1.0 / math.tan(elev) if rng.random() < 0.85 else 0.0,
        shadow_dark=rng.uniform(0.25, 0.6),
        soft=rng.uniform(0, 2.5) if rng.random() < 0.5 else 0.0,
        lean=lean_mag * np.array([math.cos(lean_az), math.sin(lean_az)]),
    )
    dark = np.zeros((size, size), np.float32)
    _distractors(rng, img, allowed, px_m, light, dark)
    # Vehicles: driving (spread), queued (nose to tail), parked (in bays), scattered.
    boxes, classes, footprints = [], [], []
    occupancy = np.zeros((size, size), np.uint8)
    names = list(_SIZES)
    share = np.array([_SIZES[n][3] for n in names])
    density = rng.uniform(0.2, 1.0)
    for kind, p0, u, w in slots:
        if kind == "bay":
            if rng.random() > density:
                continue
            pos = [p0]
        else:
            queued = rng.random() < 0.4
            gap = rng.uniform(1.0, 3.0) if queued else rng.uniform(6, 40)
            t = -1.5 * size + rng.uniform(0, gap * px_m)
            pos = []
            while t < 1.5 * size:
                pos.append(p0 + u * t)
                t += (gap + 5.0) * px_m * rng.uniform(0.8, 1.3)
        for p in pos:
            cls = "car" if kind == "bay" and rng.random() < 0.9 else str(rng.choice(names, p=share / share.sum()))
            L, W, h = _vehicle_dims(rng, cls, px_m)
            if kind == "bay" and L > 6.5 * px_m:
                cls, (L, W, h) = "car", _vehicle_dims(rng, "car", px_m)
            a = math.atan2(u[1], u[0]) + rng.normal(0, 0.03 if kind == "lane" else 0.06)
            uu = np.array([math.cos(a), math.sin(a)])
            c = p + np.array([-uu[1], uu[0]]) * rng.normal(0, 0.15) * w
            if not (-L < c[0] < size + L and -L < c[1] < size + L):
                continue
            mask = np.zeros_like(occupancy)
            _fill(mask, _rect(c, L + 0.6 * px_m, W + 0.4 * px_m, uu), (255,))
            if (occupancy & mask).any():
                continue
            occupancy |= mask
            footprints.append((cls, c, uu, L, W, h))
    n_scatter = int(rng.integers(0, 3))
    for _ in range(n_scatter):
        cls = str(rng.choice(names, p=share / share.sum()))
        L, W, h = _vehicle_dims(rng, cls, px_m)
        a = rng.uniform(-math.pi, math.pi)
        uu = np.array([math.cos(a), math.sin(a)])
        c = rng.uniform(0, size, 2)
        mask = np.zeros_like(occupancy)
        _fill(mask, _rect(c, L + 0.6 * px_m, W + 0.4 * px_m, uu), (255,))
        if (occupancy & mask).any():
            continue
        occupancy |= mask
        footprints.append((cls, c, uu, L, W, h))
    for _cls, c, uu, L, W, h in footprints:
        _shadow(dark, _rect(c, L, W, uu), h, light)
    if light.soft > 0:
        dark = cv2.GaussianBlur(dark, (0, 0), light.soft)
    img *= (1.0 - light.shadow_dark * np.clip(dark, 0, 1))[..., None]
    for cls, c, uu, L, W, h in footprints:
        _draw_vehicle(rng, img, cls, c, uu, L, W, h, light, style)
        ang = math.degrees(math.atan2(uu[1], uu[0]))
        ang = (ang + 90.0) % 180.0 - 90.0
        if ang == -90.0:
            ang = 90.0
        if 0 <= c[0] < size and 0 <= c[1] < size:
            boxes.append([c[0], c[1], L, W, ang])
            classes.append(CLASSES.index(cls))
    out = np.clip(img, 0, 255).astype(np.uint8)
    return out, np.asarray(boxes, np.float64).reshape(-1, 5), np.asarray(classes, np.int64)
