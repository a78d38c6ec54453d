"""Sensor noise: Gaussian grey-level noise added to each frame.

One noise field a little larger than the frame is drawn once; each frame
adds a crop of it at a random offset, which is fast and, at the scale of a
pixel, indistinguishable from fresh noise per frame.
"""

from __future__ import annotations

import cv2
import numpy as np

_PAD = 64
_CHUNK_ROWS = 256


class SensorNoise:
    """Adds zero-mean Gaussian noise of standard deviation ``std`` (grey levels).

    Args:
        resolution: ``(width, height)`` of the frames.
        std: Standard deviation in 8-bit grey levels; 0 adds nothing.
        rng: Source of the noise field and of the per-frame offsets.

    Example:
        >>> import numpy as np
        >>> noise = SensorNoise((64, 64), 2.0, np.random.default_rng(0))
        >>> img = np.full((64, 64, 3), 100, np.uint8)
        >>> noise.apply(img)
        >>> 1.5 < float(img.std()) < 2.5
        True
    """

    def __init__(self, resolution: tuple[int, int], std: float, rng: np.random.Generator):
        self.resolution = resolution
        self.rng = rng
        self._plus: np.ndarray | None = None
        self._minus: np.ndarray | None = None
        if std <= 0:
            return
        w, h = resolution
        plus = np.empty((h + _PAD, w + _PAD, 3), np.uint8)
        minus = np.empty_like(plus)
        for r0 in range(0, h + _PAD, _CHUNK_ROWS):
            rows = min(_CHUNK_ROWS, h + _PAD - r0)
            n = np.rint(
                rng.standard_normal((rows, w + _PAD, 3), dtype=np.float32) * np.float32(std)
            )
            plus[r0 : r0 + rows] = np.clip(n, 0, 255).astype(np.uint8)
            minus[r0 : r0 + rows] = np.clip(-n, 0, 255).astype(np.uint8)
        self._plus, self._minus = plus, minus

    def apply(self, image: np.ndarray) -> None:
        """Add noise to a BGR uint8 frame in place (saturating at 0 and 255)."""
        if self._plus is None or self._minus is None:
            return
        w, h = self.resolution
        oy, ox = (int(v) for v in self.rng.integers(0, _PAD + 1, size=2))
        cv2.add(image, self._plus[oy : oy + h, ox : ox + w], dst=image)
        cv2.subtract(image, self._minus[oy : oy + h, ox : ox + w], dst=image)
