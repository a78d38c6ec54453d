"""Drawing straight onto a YUV 4:2:0 picture, in colour.

Decoded H.264 frames are YUV 4:2:0 and the encoder wants YUV 4:2:0 back;
converting every 4K frame to BGR and back would cost more than the drawing
itself. :class:`YuvCanvas` draws each shape twice instead: into the luma
plane at full resolution and into both chroma planes at half resolution,
with the shape's colour converted once to BT.601 limited-range YUV.

Example:
    >>> import numpy as np
    >>> buf = np.zeros((6 * 3 // 2, 8), np.uint8)  # an 8x6 yuv420p picture
    >>> c = YuvCanvas(buf, 8, 6)
    >>> c.polyline(np.array([[0, 0], [7, 5]]), (0, 0, 255), 1)
    >>> int(c.y[0, 0]) > 0
    True
"""

from __future__ import annotations

import cv2
import numpy as np

__all__ = ["YuvCanvas", "bgr_to_yuv"]

_FONT = cv2.FONT_HERSHEY_SIMPLEX


def bgr_to_yuv(bgr: tuple[int, int, int]) -> tuple[int, int, int]:
    """BT.601 limited-range Y, U (Cb), V (Cr) of a BGR colour (0-255 each)."""
    b, g, r = (c / 255.0 for c in bgr)
    y = 16 + 65.481 * r + 128.553 * g + 24.966 * b
    u = 128 - 37.797 * r - 74.203 * g + 112.0 * b
    v = 128 + 112.0 * r - 93.786 * g - 18.214 * b
    return int(round(y)), int(round(u)), int(round(v))


class YuvCanvas:
    """Views on the three planes of a contiguous yuv420p buffer, with drawing calls.

    Args:
        buf: (height * 3 / 2, width) uint8 array, the layout of PyAV's
            ``VideoFrame.to_ndarray()`` for ``yuv420p``; drawn on in place.
        width, height: Picture size in pixels (both even).
    """

    def __init__(self, buf: np.ndarray, width: int, height: int) -> None:
        if width % 2 or height % 2:
            raise ValueError(f"yuv420p picture size must be even, got {width}x{height}")
        if buf.shape != (height * 3 // 2, width):
            raise ValueError(f"expected a ({height * 3 // 2}, {width}) yuv420p buffer, got {buf.shape}")
        self.width, self.height = width, height
        flat = buf.reshape(-1)
        n = width * height
        self.y = flat[:n].reshape(height, width)
        self.u = flat[n : n + n // 4].reshape(height // 2, width // 2)
        self.v = flat[n + n // 4 :].reshape(height // 2, width // 2)

    @staticmethod
    def _pts(points: np.ndarray, f: float) -> np.ndarray:
        return np.round(np.asarray(points, np.float64) * f * 16).astype(np.int32).reshape(-1, 1, 2)

    def polyline(self, points: np.ndarray, bgr: tuple[int, int, int], thickness: int, closed: bool = False) -> None:
        """Draw a polyline through (K, 2) points (pixels)."""
        if len(points) < 2 or not np.isfinite(points).all():
            return
        y, u, v = bgr_to_yuv(bgr)
        cv2.polylines(self.y, [self._pts(points, 1.0)], closed, y, thickness, cv2.LINE_AA, 4)
        half = max(1, thickness // 2)
        cv2.polylines(self.u, [self._pts(points, 0.5)], closed, u, half, cv2.LINE_8, 4)
        cv2.polylines(self.v, [self._pts(points, 0.5)], closed, v, half, cv2.LINE_8, 4)

    def rect(self, x1: float, y1: float, x2: float, y2: float, bgr: tuple[int, int, int], filled: bool = False, thickness: int = 1) -> None:
        """Draw an axis-aligned rectangle (pixels); ``filled`` paints it solid."""
        if not np.isfinite([x1, y1, x2, y2]).all():
            return
        y, u, v = bgr_to_yuv(bgr)
        t = -1 if filled else thickness
        cv2.rectangle(self.y, (int(x1), int(y1)), (int(x2), int(y2)), y, t)
        th = -1 if filled else max(1, thickness // 2)
        cv2.rectangle(self.u, (int(x1) // 2, int(y1) // 2), (int(x2) // 2, int(y2) // 2), u, th)
        cv2.rectangle(self.v, (int(x1) // 2, int(y1) // 2), (int(x2) // 2, int(y2) // 2), v, th)

    def cross(self, x: float, y: float, size: int, bgr: tuple[int, int, int], thickness: int) -> None:
        """Draw a ``+`` marker with a circle around it, centred at (x, y)."""
        if not np.isfinite([x, y]).all():
            return
        self.polyline(np.array([[x - size, y], [x + size, y]]), bgr, thickness)
        self.polyline(np.array([[x, y - size], [x, y + size]]), bgr, thickness)
        yy, u, v = bgr_to_yuv(bgr)
        cv2.circle(self.y, (int(x), int(y)), size, yy, thickness, cv2.LINE_AA)
        cv2.circle(self.u, (int(x) // 2, int(y) // 2), size // 2, u, max(1, thickness // 2))
        cv2.circle(self.v, (int(x) // 2, int(y) // 2), size // 2, v, max(1, thickness // 2))

    def label(self, text: str, x: float, y: float, scale: float, bgr: tuple[int, int, int]) -> None:
        """White text on a box of colour ``bgr`` whose bottom-left corner is (x, y)."""
        if not text or not np.isfinite([x, y]).all():
            return
        thick = max(1, int(round(scale * 1.5)))
        (w, h), base = cv2.getTextSize(text, _FONT, scale, thick)
        pad = max(1, int(round(2 * scale)))
        x = int(min(max(x, 0), self.width - w - 2 * pad))
        y = int(min(max(y, h + base + 2 * pad), self.height))
        dark = tuple(int(c * 0.55) for c in bgr)
        self.rect(x, y - h - base - 2 * pad, x + w + 2 * pad, y, dark, filled=True)
        cv2.putText(self.y, text, (x + pad, y - base - pad), _FONT, scale, 235, thick, cv2.LINE_AA)
