"""Ground rasters: a metric pixel grid, exact-coverage rectangles and value noise.

A :class:`Grid` is a north-up raster of the ground plane: column ``c``,
row ``r`` has its centre at world ``(x_min + c / s, y_max - r / s)`` where
``s`` is pixels per metre (pixel centres at integers, as in OpenCV).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class Grid:
    """A ground raster.

    Attributes:
        x_min: World x of the centre of column 0.
        y_max: World y of the centre of row 0.
        px_per_m: Pixels per metre.
        width: Columns.
        height: Rows.

    Example:
        >>> g = Grid.covering(0.0, 10.0, -5.0, 5.0, 2.0)
        >>> g.width, g.height
        (21, 21)
    """

    x_min: float
    y_max: float
    px_per_m: float
    width: int
    height: int

    @classmethod
    def covering(
        cls, x_min: float, x_max: float, y_min: float, y_max: float, px_per_m: float
    ) -> Grid:
        """The smallest grid at ``px_per_m`` whose pixel centres span the box."""
        w = int(math.ceil((x_max - x_min) * px_per_m)) + 1
        h = int(math.ceil((y_max - y_min) * px_per_m)) + 1
        return cls(float(x_min), float(y_max), float(px_per_m), max(w, 1), max(h, 1))

    @property
    def x_max(self) -> float:
        """World x of the centre of the last column."""
        return self.x_min + (self.width - 1) / self.px_per_m

    @property
    def y_min(self) -> float:
        """World y of the centre of the last row."""
        return self.y_max - (self.height - 1) / self.px_per_m

    def pixel_to_world(self) -> np.ndarray:
        """3x3 affine matrix from grid pixels ``(c, r, 1)`` to ground ``(x, y, 1)``."""
        s = self.px_per_m
        return np.array([[1.0 / s, 0.0, self.x_min], [0.0, -1.0 / s, self.y_max], [0.0, 0.0, 1.0]])

    def _coverage(self, lo: float, hi: float, n: int) -> tuple[int, np.ndarray]:
        """Coverage of pixel-unit interval ``[lo, hi]`` over pixels ``[c, c + 1]``."""
        c0 = max(int(math.floor(lo)), 0)
        c1 = min(int(math.ceil(hi)), n)
        if c1 <= c0:
            return 0, np.zeros(0, dtype=np.float32)
        c = np.arange(c0, c1, dtype=np.float64)
        cov = np.clip(np.minimum(hi, c + 1.0) - np.maximum(lo, c), 0.0, 1.0)
        return c0, cov.astype(np.float32)

    def rect_coverage(
        self, x0: float, x1: float, y0: float, y1: float
    ) -> tuple[slice, slice, np.ndarray]:
        """The fraction of each pixel's area covered by a ground rectangle.

        Returns:
            Row slice, column slice and the (rows, cols) float32 coverage there.
        """
        s = self.px_per_m
        c0, cx = self._coverage(
            (x0 - self.x_min) * s + 0.5, (x1 - self.x_min) * s + 0.5, self.width
        )
        r0, cy = self._coverage(
            (self.y_max - y1) * s + 0.5, (self.y_max - y0) * s + 0.5, self.height
        )
        return slice(r0, r0 + cy.size), slice(c0, c0 + cx.size), np.outer(cy, cx)

    def blend_rect(
        self,
        image: np.ndarray,
        x0: float,
        x1: float,
        y0: float,
        y1: float,
        colour: np.ndarray | tuple[float, float, float],
        opacity: float = 1.0,
    ) -> None:
        """Paint a ground rectangle into a float32 (H, W, 3) image, anti-aliased exactly."""
        rs, cs, cov = self.rect_coverage(x0, x1, y0, y1)
        if cov.size == 0:
            return
        col = np.asarray(colour, dtype=np.float32)
        region = image[rs, cs]
        region += (col - region) * (cov * np.float32(opacity))[..., None]

    def world_to_pixel(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Grid pixel coordinates of ground points."""
        s = self.px_per_m
        return (np.asarray(x) - self.x_min) * s, (self.y_max - np.asarray(y)) * s


class ValueNoise:
    """Smooth random noise on the ground: a random lattice with cubic interpolation.

    The same instance samples the same noise at any grid resolution, so
    coarse and fine ground rasters agree.

    Args:
        rng: Source of the lattice values.
        cell_m: Lattice spacing in metres.
        extent: ``(x_min, x_max, y_min, y_max)`` the noise must cover.

    Example:
        >>> import numpy as np
        >>> n = ValueNoise(np.random.default_rng(0), 2.0, (0.0, 20.0, 0.0, 10.0))
        >>> n.sample(Grid.covering(0.0, 20.0, 0.0, 10.0, 1.0)).shape
        (11, 21)
    """

    def __init__(
        self, rng: np.random.Generator, cell_m: float, extent: tuple[float, float, float, float]
    ):
        x_min, x_max, y_min, y_max = extent
        self.cell_m = float(cell_m)
        self.x0 = math.floor(x_min / cell_m) * cell_m - 3.0 * cell_m
        self.y1 = math.ceil(y_max / cell_m) * cell_m + 3.0 * cell_m
        nx = int(math.ceil((x_max - self.x0) / cell_m)) + 4
        ny = int(math.ceil((self.y1 - y_min) / cell_m)) + 4
        # Unit variance after cubic interpolation is about 0.6; scale to roughly unit std.
        self.lattice = (rng.standard_normal((ny, nx), dtype=np.float32) * 1.6).astype(np.float32)

    def sample(self, grid: Grid) -> np.ndarray:
        """The noise at every pixel centre of ``grid`` as float32 (H, W)."""
        k = 1.0 / (grid.px_per_m * self.cell_m)
        M = np.array(
            [
                [k, 0.0, (grid.x_min - self.x0) / self.cell_m],
                [0.0, k, (self.y1 - grid.y_max) / self.cell_m],
            ]
        )
        return cv2.warpAffine(
            self.lattice,
            M,
            (grid.width, grid.height),
            flags=cv2.INTER_CUBIC | cv2.WARP_INVERSE_MAP,
            borderMode=cv2.BORDER_REFLECT,
        )
