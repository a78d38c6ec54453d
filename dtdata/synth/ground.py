"""The static ground (road, verge, scenery) as orthophotos, warped into each frame.

The ground is rendered once into north-up orthophotos of a few resolutions
("levels", each half the pixels per metre of the one before). Level 0 has
about 1.25 pixels per ground sampling distance of the finest image pixel.
Each band of image rows takes its picture from the coarsest level that is
still at least as fine as the ground sampling there, so that far rows of an
oblique view do not alias. Per frame, each band is one
``cv2.warpPerspective`` with the frame's ground-to-image homography.

The texture is computed from world coordinates (value noise whose finer
octaves are left out at coarser levels), so the levels agree with each
other. A curved road is painted per pixel from the pixel's road
coordinates (:mod:`dtdata.synth.shape`), anti-aliased by the overlap of
the pixel's extent across and along the road with each stripe.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from dtdata.synth.camera import Camera
from dtdata.synth.raster import Grid, ValueNoise
from dtdata.synth.road import BARRIER_HALF_WIDTH, MarkingLine, RoadLayout, interval_coverage
from dtdata.synth.scenery import Scenery, create_scenery
from dtdata.synth.shape import RoadShape

log = logging.getLogger(__name__)

OVERSAMPLE = 1.25
MAX_LEVELS = 7
LEVEL_PIXEL_BUDGET = 48_000_000
STRIP_ROWS = 1024
_CURVE_ROWS = 64
"""Rows of a level whose curved road is painted at a time (bounds the memory)."""
_OCTAVES = (40.0, 10.0, 2.5, 0.6, 0.15, 0.04)
_FINE_AMPLITUDE = {0.6: 0.05, 0.15: 0.05, 0.04: 0.04}

GRASS = np.array([58.0, 118.0, 86.0], np.float32)
DRY_GRASS = np.array([72.0, 128.0, 138.0], np.float32)
ASPHALT = np.array([90.0, 91.0, 95.0], np.float32)
CONCRETE = np.array([165.0, 168.0, 170.0], np.float32)
PAINT = np.array([228.0, 230.0, 230.0], np.float32)


@dataclass(frozen=True)
class Band:
    """Image rows ``row0 <= v < row1`` drawn from orthophoto ``level``."""

    row0: int
    row1: int
    level: int


@dataclass(frozen=True, eq=False)
class GroundLevel:
    """One orthophoto: its grid and BGR uint8 image."""

    grid: Grid
    image: np.ndarray


def far_distance(altitude: float) -> float:
    """Ground distance from the camera beyond which nothing is rendered."""
    return 25.0 * altitude


def image_points_on_ground(camera: Camera, pixels: np.ndarray, max_distance: float) -> np.ndarray:
    """Ground points seen at ``pixels``; rays missing the ground or reaching beyond
    ``max_distance`` from the camera foot are cut at that distance."""
    px = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
    rays = np.c_[px, np.ones(len(px))] @ np.linalg.inv(camera.K).T @ camera.R
    c = camera.center
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = np.where(rays[:, 2] < -1e-9, -c[2] / rays[:, 2], np.inf)
    horiz = np.linalg.norm(rays[:, :2], axis=1)
    reach = np.where(horiz > 0, max_distance / np.maximum(horiz, 1e-12), np.inf)
    lam = np.minimum(lam, reach)
    return c[:2] + lam[:, None] * rays[:, :2]


def _row_sampling(camera: Camera, max_distance: float) -> np.ndarray:
    """Ground size (m) of one pixel per image row: the finest across the row."""
    w, h = camera.resolution
    rows = np.arange(h, dtype=np.float64)
    cols = np.array([0.0, w / 4.0, w / 2.0, 3.0 * w / 4.0, w - 1.0])
    u, v = np.meshgrid(cols, rows)
    base = np.c_[u.ravel(), v.ravel()]
    p0 = image_points_on_ground(camera, base, max_distance)
    px = image_points_on_ground(camera, base + [1.0, 0.0], max_distance)
    py = image_points_on_ground(camera, base + [0.0, 1.0], max_distance)
    a, b = px - p0, py - p0
    area = np.abs(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])
    g = np.sqrt(area).reshape(h, len(cols))
    reach = np.linalg.norm(p0 - camera.center[:2], axis=1).reshape(h, len(cols))
    g = np.where(np.isfinite(g) & (g > 0) & (reach < 0.999 * max_distance), g, np.inf)
    g = g.min(axis=1)
    # Rows cut at the far distance are as coarse as the coarsest row that is not.
    finite = np.isfinite(g)
    return np.where(finite, g, g[finite].max() if np.any(finite) else 1.0)


def _bands(levels: np.ndarray) -> list[Band]:
    bands: list[Band] = []
    start = 0
    for r in range(1, len(levels) + 1):
        if r == len(levels) or levels[r] != levels[start]:
            bands.append(Band(start, r, int(levels[start])))
            start = r
    return bands


def _level_extent(
    cameras: Sequence[Camera], bands: list[Band], max_distance: float, margin: float
) -> tuple[float, float, float, float]:
    w = cameras[0].resolution[0]
    pts = []
    for cam in cameras:
        for b in bands:
            corners = np.array(
                [
                    [-0.5, b.row0 - 0.5],
                    [w - 0.5, b.row0 - 0.5],
                    [-0.5, b.row1 - 0.5],
                    [w - 0.5, b.row1 - 0.5],
                ]
            )
            pts.append(image_points_on_ground(cam, corners, max_distance))
    p = np.vstack(pts)
    c = cameras[0].center
    x_min = max(p[:, 0].min() - margin, c[0] - max_distance)
    x_max = min(p[:, 0].max() + margin, c[0] + max_distance)
    y_min = max(p[:, 1].min() - margin, c[1] - max_distance)
    y_max = min(p[:, 1].max() + margin, c[1] + max_distance)
    return float(x_min), float(x_max), float(y_min), float(y_max)


class GroundRenderer:
    """Renders the empty road and verge as seen by any camera near the reference.

    Build it with :func:`build_ground`.
    """

    def __init__(
        self,
        levels: list[GroundLevel],
        bands: list[Band],
        resolution: tuple[int, int],
        blend_rows: int,
    ):
        self.levels = levels
        self.bands = bands
        self.resolution = resolution
        self.blend_rows = blend_rows
        self.border = tuple(float(v) for v in GRASS)

    def _warp(
        self, H: np.ndarray, level: int, row0: int, row1: int, dst: np.ndarray | None = None
    ) -> np.ndarray:
        grid_to_image = H @ self.levels[level].grid.pixel_to_world()
        shift = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, -row0], [0.0, 0.0, 1.0]])
        return cv2.warpPerspective(
            self.levels[level].image,
            shift @ grid_to_image,
            (self.resolution[0], row1 - row0),
            dst=dst,
            flags=cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_CONSTANT,
            borderValue=self.border,
        )

    def render(self, camera: Camera) -> np.ndarray:
        """The empty ground seen by ``camera``, BGR uint8 (height, width, 3).

        Where two levels meet, they are cross-faded over ``blend_rows`` rows
        on each side so that no seam shows.
        """
        w, h = self.resolution
        out = np.empty((h, w, 3), dtype=np.uint8)
        H = camera.ground_to_image_homography()
        for band in self.bands:
            self._warp(H, band.level, band.row0, band.row1, dst=out[band.row0 : band.row1])
        for above, below in zip(self.bands[:-1], self.bands[1:], strict=True):
            z = min(self.blend_rows, (above.row1 - above.row0) // 2, (below.row1 - below.row0) // 2)
            if z < 1:
                continue
            r = below.row0
            ramp = (np.arange(z, dtype=np.float32) + 0.5) / (2.0 * z)
            other = self._warp(H, below.level, r - z, r).astype(np.float32)
            mine = out[r - z : r].astype(np.float32)
            wgt = ramp[:, None, None]
            out[r - z : r] = np.rint(mine + (other - mine) * wgt).astype(np.uint8)
            other = self._warp(H, above.level, r, r + z).astype(np.float32)
            mine = out[r : r + z].astype(np.float32)
            wgt = (0.5 - ramp)[:, None, None]
            out[r : r + z] = np.rint(mine + (other - mine) * wgt).astype(np.uint8)
        return out


def build_ground(
    road: RoadLayout,
    cameras: Sequence[Camera],
    altitude: float,
    rng: np.random.Generator,
    shape: RoadShape | None = None,
) -> GroundRenderer:
    """Render the orthophoto levels that cover every view along the camera path.

    Args:
        road: The road to draw.
        cameras: The reference camera first, then cameras sampled along the clip.
        altitude: Reference camera height, which sets how far the ground reaches.
        rng: Source of the texture and scenery.
        shape: The road's centre line; ``None`` or straight: along x.

    Returns:
        A renderer for per-frame ground images.
    """
    ref = cameras[0]
    far = far_distance(altitude)
    g_row = _row_sampling(ref, far)
    g_min = float(np.min(g_row))
    s0 = OVERSAMPLE / g_min
    with np.errstate(divide="ignore"):
        lv = np.floor(np.log2(OVERSAMPLE * g_row / g_min))
    lv = np.clip(np.nan_to_num(lv, posinf=MAX_LEVELS - 1), 0, MAX_LEVELS - 1).astype(int)
    bands = _bands(lv)
    w, h = ref.resolution
    blend = max(4, h // 40)
    # Each level also covers the rows where it is cross-faded into its neighbours.
    reach = [Band(max(b.row0 - blend, 0), min(b.row1 + blend, h), b.level) for b in bands]
    grids: dict[int, Grid] = {}
    for k in sorted({b.level for b in bands}):
        s = s0 / 2**k
        ext = _level_extent(cameras, [b for b in reach if b.level == k], far, 2.0 + 4.0 / s)
        npx = (ext[1] - ext[0]) * (ext[3] - ext[2]) * s * s
        if npx > LEVEL_PIXEL_BUDGET:
            s *= math.sqrt(LEVEL_PIXEL_BUDGET / npx)
            log.debug("ground level %d reduced to %.2f px/m to fit the pixel budget", k, s)
        grids[k] = Grid.covering(ext[0], ext[1], ext[2], ext[3], s)
    union = (
        min(g.x_min for g in grids.values()),
        max(g.x_max for g in grids.values()),
        min(g.y_min for g in grids.values()),
        max(g.y_max for g in grids.values()),
    )
    noises: dict[float, ValueNoise] = {}
    for cell in _OCTAVES:
        users = [g for g in grids.values() if cell * g.px_per_m >= 2.0 or cell >= 10.0]
        if not users:
            continue
        ext = (
            min(g.x_min for g in users) - 1.0,
            max(g.x_max for g in users) + 1.0,
            min(g.y_min for g in users) - 1.0,
            max(g.y_max for g in users) + 1.0,
        )
        noises[cell] = ValueNoise(rng, cell, ext)
    curved = shape if shape is not None and not shape.straight else None
    clear = None if curved is None else curved.rect_clear
    scenery = create_scenery(rng, union, road.paved_half_width + 1.5, clear)
    levels: list[GroundLevel] = []
    for k in range(max(grids) + 1):
        if k not in grids:
            levels.append(GroundLevel(Grid(0.0, 0.0, 1.0, 1, 1), np.zeros((1, 1, 3), np.uint8)))
            continue
        grid = grids[k]
        log.debug(
            "ground level %d: %dx%d px at %.2f px/m", k, grid.width, grid.height, grid.px_per_m
        )
        levels.append(GroundLevel(grid, _render_level(grid, road, scenery, noises, curved)))
    return GroundRenderer(levels, bands, ref.resolution, blend)


def _render_level(
    grid: Grid,
    road: RoadLayout,
    scenery: Scenery,
    noises: dict[float, ValueNoise],
    curved: RoadShape | None = None,
) -> np.ndarray:
    image = np.empty((grid.height, grid.width, 3), dtype=np.uint8)
    for r0 in range(0, grid.height, STRIP_ROWS):
        rows = min(STRIP_ROWS, grid.height - r0)
        strip = Grid(grid.x_min, grid.y_max - r0 / grid.px_per_m, grid.px_per_m, grid.width, rows)
        image[r0 : r0 + rows] = _render_strip(strip, road, scenery, noises, curved)
    return image


def _render_strip(
    grid: Grid,
    road: RoadLayout,
    scenery: Scenery,
    noises: dict[float, ValueNoise],
    curved: RoadShape | None = None,
) -> np.ndarray:
    usable = {c: n for c, n in noises.items() if c * grid.px_per_m >= 2.0 or c >= 10.0}
    low = 0.7 * usable[40.0].sample(grid) + 0.5 * usable[10.0].sample(grid)
    mid = usable[2.5].sample(grid) if 2.5 in usable else np.zeros_like(low)
    fine = np.zeros_like(low)
    for cell, amp in _FINE_AMPLITUDE.items():
        if cell in usable:
            fine += np.float32(amp) * usable[cell].sample(grid)
    t = np.clip(0.5 + 0.45 * low, 0.0, 1.0)[..., None]
    img = GRASS * (1.0 - t) + DRY_GRASS * t
    img *= (1.0 + 0.08 * mid + 1.2 * fine)[..., None]
    scenery.draw(img, grid)
    if curved is not None:
        _draw_curved_road(img, grid, road, curved)
    else:
        x0, x1 = grid.x_min - 1.0, grid.x_max + 1.0
        half = road.paved_half_width
        grid.blend_rect(img, x0, x1, -half, half, ASPHALT)
        grid.blend_rect(img, x0, x1, -BARRIER_HALF_WIDTH, BARRIER_HALF_WIDTH, CONCRETE)
        for m in road.markings(x0, x1):
            grid.blend_rect(img, m.x0, m.x1, m.y0, m.y1, PAINT)
    img *= (1.0 + 0.04 * mid + fine)[..., None]
    return np.clip(img + 0.5, 0.0, 255.0).astype(np.uint8)


def _draw_curved_road(img: np.ndarray, grid: Grid, road: RoadLayout, shape: RoadShape) -> None:
    """Paint asphalt, barrier and markings of a curved road into a float32 strip, anti-aliased.

    Each pixel near the road is taken to (s, n); a feature covering
    ``[a, b]`` in n covers the pixel's ``[n - h, n + h]`` by the overlap
    (``h`` half a pixel), and along the road the pixel spans ``h * R / rho``
    of s, where ``rho`` is its distance from the circle's centre.
    """
    R = float(shape.radius)  # type: ignore[arg-type]
    h = 0.5 / grid.px_per_m
    band = road.paved_half_width + 2.0 * h
    lines = road.marking_lines()
    for r0 in range(0, grid.height, _CURVE_ROWS):
        block = Grid(
            grid.x_min,
            grid.y_max - r0 / grid.px_per_m,
            grid.px_per_m,
            grid.width,
            min(_CURVE_ROWS, grid.height - r0),
        )
        r, c = _annulus_pixels(block, R, band)
        if r.size == 0:
            continue
        r += r0
        x = grid.x_min + c / grid.px_per_m
        dy = R - (grid.y_max - r / grid.px_per_m)
        n = R - np.hypot(x, dy)
        near = np.abs(n) < band
        if np.any(near):
            r, c, n = r[near], c[near], n[near]
            s = R * np.arctan2(x[near], dy[near])
            img[r, c] = _paint_road(img[r, c], road, lines, s, n, h, h * R / (R - n))


def _paint_road(
    px: np.ndarray,
    road: RoadLayout,
    lines: list[MarkingLine],
    s: np.ndarray,
    n: np.ndarray,
    h: float,
    hs: np.ndarray,
) -> np.ndarray:
    """Blend asphalt, barrier and marking lines into pixels (M, 3) at road coordinates (s, n)."""
    half = road.paved_half_width
    for a, colour in ((half, ASPHALT), (BARRIER_HALF_WIDTH, CONCRETE)):
        px += (colour - px) * interval_coverage(n, -a, a, h).astype(np.float32)[:, None]
    for line in lines:
        near = np.abs(n - line.y) < line.width / 2.0 + h
        if not np.any(near):
            continue
        cov = interval_coverage(n[near], line.y - line.width / 2.0, line.y + line.width / 2.0, h)
        cov *= line.painted(s[near], hs[near])
        sub = px[near]
        sub += (PAINT - sub) * cov.astype(np.float32)[:, None]
        px[near] = sub
    return px


def _annulus_pixels(grid: Grid, R: float, band: float) -> tuple[np.ndarray, np.ndarray]:
    """Rows and columns of the pixels whose centres may lie within ``band`` of the
    circle of radius ``R`` about ``(0, R)`` (a superset by up to a pixel at each end
    of a run), each pixel once."""
    s = grid.px_per_m
    dy = R - (grid.y_max - np.arange(grid.height) / s)
    x_out = np.sqrt(np.maximum((R + band) ** 2 - dy * dy, 0.0))
    x_in = np.sqrt(np.maximum((R - band) ** 2 - dy * dy, 0.0))

    def columns(x: np.ndarray, rounding: np.ufunc) -> np.ndarray:
        return np.clip(rounding((x - grid.x_min) * s), 0, grid.width).astype(np.int64)

    # Per row, a run of columns at x > 0 and one at x < 0, [c0, c1) each; the
    # left run stops where the right one starts, where the band reaches x = 0.
    right = columns(x_in, np.floor), columns(x_out, np.ceil) + 1
    left = columns(-x_out, np.floor), np.minimum(columns(-x_in, np.ceil) + 1, right[0])
    rows, cols = [], []
    for c0, c1 in (right, left):
        count = np.where(x_out > 0, np.maximum(np.minimum(c1, grid.width) - c0, 0), 0)
        r = np.repeat(np.arange(grid.height), count)
        first = np.repeat(c0 - np.cumsum(count) + count, count)
        rows.append(r)
        cols.append(first + np.arange(r.size))
    return np.concatenate(rows), np.concatenate(cols)
