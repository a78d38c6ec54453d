"""Static things beside the road: soil patches, buildings, parking lots, trees.

They give a feature tracker static texture to lock on to. Everything is
flat (drawn into the ground raster) and kept off the paved road, straight or
curved.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import cv2
import numpy as np

from dtdata.synth.raster import Grid

_PATCH_COLOURS = np.array(
    [[70, 98, 128], [120, 128, 132], [60, 105, 112], [92, 120, 140]], np.float32
)
_ROOF_COLOURS = np.array(
    [[70, 80, 150], [110, 110, 115], [150, 150, 150], [60, 70, 110], [170, 175, 180]], np.float32
)
_CAR_COLOURS = np.array(
    [[235, 235, 235], [185, 185, 190], [40, 40, 42], [120, 60, 20], [35, 35, 160], [140, 140, 140]],
    np.float32,
)


@dataclass(frozen=True)
class Patch:
    """A flat rectangle with a colour and opacity."""

    x0: float
    x1: float
    y0: float
    y1: float
    colour: tuple[float, float, float]
    opacity: float


@dataclass(frozen=True)
class Tree:
    """A round crown seen from above."""

    x: float
    y: float
    radius: float
    colour: tuple[float, float, float]


@dataclass(frozen=True)
class Scenery:
    """All static objects, drawn in order: patches first, then trees."""

    patches: tuple[Patch, ...]
    trees: tuple[Tree, ...]

    def draw(self, image: np.ndarray, grid: Grid) -> None:
        """Paint the objects that fall inside ``grid`` into a float32 (H, W, 3) image."""
        for p in self.patches:
            if p.x1 < grid.x_min or p.x0 > grid.x_max or p.y1 < grid.y_min or p.y0 > grid.y_max:
                continue
            grid.blend_rect(image, p.x0, p.x1, p.y0, p.y1, p.colour, p.opacity)
        shift = 4
        scale = 1 << shift
        for t in self.trees:
            if t.x + t.radius < grid.x_min or t.x - t.radius > grid.x_max:
                continue
            if t.y + t.radius < grid.y_min or t.y - t.radius > grid.y_max:
                continue
            c, r = grid.world_to_pixel(np.array([t.x]), np.array([t.y]))
            rad = t.radius * grid.px_per_m
            centre = (int(round(float(c[0]) * scale)), int(round(float(r[0]) * scale)))
            col = tuple(float(v) for v in t.colour)
            cv2.circle(image, centre, max(int(rad * scale), 1), col, -1, cv2.LINE_AA, shift)
            light = tuple(min(255.0, v * 1.25) for v in col)
            off = (int(centre[0] - 0.25 * rad * scale), int(centre[1] - 0.25 * rad * scale))
            cv2.circle(image, off, max(int(0.55 * rad * scale), 1), light, -1, cv2.LINE_AA, shift)


def _uniform_count(rng: np.random.Generator, area: float, per_m2: float) -> int:
    return int(rng.poisson(area * per_m2))


#: ``clear(x0, x1, y0, y1, keep_out)``: whether a world rectangle keeps
#: more than ``keep_out`` from a curved road's centre line.
RectClear = Callable[[float, float, float, float, float], bool]


def create_scenery(
    rng: np.random.Generator,
    extent: tuple[float, float, float, float],
    keep_out: float,
    clear: RectClear | None = None,
) -> Scenery:
    """Random static objects over ``extent`` with none closer than ``keep_out`` to the road's centre line.

    Args:
        rng: Source of positions, sizes and colours.
        extent: ``(x_min, x_max, y_min, y_max)`` in metres.
        keep_out: Objects keep more than this from the road's centre line
            (``|y| > keep_out`` on the straight road): the paved road plus a verge.
        clear: For a curved road: tells whether an object's footprint (a
            tree's bounding square, a whole parking lot) keeps ``keep_out``
            from the road; objects that do not are not placed. ``None``: the
            straight road along y = 0.
    """
    x_min, x_max, y_min, y_max = extent
    area = max(x_max - x_min, 0.0) * max(y_max - y_min, 0.0)
    patches: list[Patch] = []
    trees: list[Tree] = []

    def random_y(half: float) -> float | None:
        for _ in range(8):
            y = float(rng.uniform(y_min, y_max))
            if abs(y) - half > keep_out:
                return y
        return None

    def random_xy(half_x: float, half_y: float) -> tuple[float, float] | None:
        """A centre for a footprint of these half-sizes that keeps off the road."""
        if clear is None:
            y = random_y(half_y)
            return None if y is None else (float(rng.uniform(x_min, x_max)), y)
        for _ in range(8):
            y, x = float(rng.uniform(y_min, y_max)), float(rng.uniform(x_min, x_max))
            if clear(x - half_x, x + half_x, y - half_y, y + half_y, keep_out):
                return x, y
        return None

    for _ in range(_uniform_count(rng, area, 1 / 1500.0)):
        w, h = rng.uniform(4.0, 30.0, size=2)
        xy = random_xy(w / 2, h / 2)
        if xy is None:
            continue
        x, y = xy
        col = _PATCH_COLOURS[rng.integers(len(_PATCH_COLOURS))] * rng.uniform(0.85, 1.15)
        patches.append(
            Patch(
                x - w / 2,
                x + w / 2,
                y - h / 2,
                y + h / 2,
                tuple(col.tolist()),
                float(rng.uniform(0.5, 0.9)),
            )
        )
    # Parking lots along the road, with parked cars.
    n_lots = _uniform_count(rng, max(x_max - x_min, 0.0), 1 / 250.0) * 2
    for _ in range(n_lots):
        lw, lh = float(rng.uniform(20.0, 50.0)), float(rng.uniform(14.0, 24.0))
        side = 1.0 if rng.random() < 0.5 else -1.0
        y0 = side * (keep_out + rng.uniform(3.0, 12.0))
        y1 = y0 + side * lh
        ya, yb = min(y0, y1), max(y0, y1)
        if yb < y_min or ya > y_max:
            continue
        x0 = float(rng.uniform(x_min, x_max))
        if clear is not None and not clear(x0, x0 + lw, ya, yb, keep_out):
            continue
        patches.append(Patch(x0, x0 + lw, ya, yb, (84.0, 86.0, 90.0), 1.0))
        stall = 2.6
        for row_y in (ya + 0.5, yb - 5.5):
            for k in range(int(lw // stall)):
                sx = x0 + k * stall
                patches.append(Patch(sx, sx + 0.12, row_y, row_y + 5.0, (215.0, 215.0, 215.0), 1.0))
                if rng.random() < 0.6:
                    col = _CAR_COLOURS[rng.integers(len(_CAR_COLOURS))] * rng.uniform(0.85, 1.1)
                    cx = sx + stall / 2
                    patches.append(
                        Patch(
                            cx - 0.9,
                            cx + 0.9,
                            row_y + 0.3,
                            row_y + 4.7,
                            tuple(np.clip(col, 0, 255).tolist()),
                            1.0,
                        )
                    )
    for _ in range(_uniform_count(rng, area, 1 / 6000.0)):
        w, h = rng.uniform(8.0, 25.0, size=2)
        # Buildings keep 6 m more (a yard): across the straight road, every way from a curved one.
        xy = random_xy(w / 2 + 6.0, h / 2 + 6.0)
        if xy is None:
            continue
        x, y = xy
        roof = _ROOF_COLOURS[rng.integers(len(_ROOF_COLOURS))] * rng.uniform(0.9, 1.1)
        patches.append(
            Patch(x - w / 2, x + w / 2, y - h / 2, y + h / 2, tuple((roof * 0.55).tolist()), 1.0)
        )
        patches.append(
            Patch(
                x - w / 2 + 0.5,
                x + w / 2 - 0.5,
                y - h / 2 + 0.5,
                y + h / 2 - 0.5,
                tuple(roof.tolist()),
                1.0,
            )
        )
        patches.append(
            Patch(
                x - w / 2 + 0.5,
                x + w / 2 - 0.5,
                y - 0.1,
                y + 0.1,
                tuple((roof * 0.7).tolist()),
                1.0,
            )
        )
    for _ in range(_uniform_count(rng, area, 1 / 250.0)):
        r = float(rng.uniform(1.2, 4.0))
        xy = random_xy(r, r)
        if xy is None:
            continue
        x, y = xy
        col = np.array([40.0, 85.0, 50.0]) * rng.uniform(0.7, 1.2)
        trees.append(Tree(x, y, r, tuple(col.tolist())))
    return Scenery(tuple(patches), tuple(trees))
