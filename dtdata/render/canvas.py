"""Drawing straight onto a YUV 4:2:0 picture, in colour.

Decoded H.264 frames are YUV 4:2:0 and the encoder wants YUV 4:2:0 back;
converting every 4K frame to BGR and back would cost more than the drawing
itself. :class:`YuvCanvas` draws each shape twice instead: into the luma
plane at full resolution and into both chroma planes at half resolution,
with the shape's colour converted once to BT.601 limited-range YUV.

Example:
    >>> import numpy as np
    >>> buf = np.zeros((6 * 3 // 2, 8), np.uint8)  # an 8x6 yuv420p picture
    >>> c = YuvCanvas.from_buffer(buf, 8, 6)
    >>> c.polyline(np.array([[0, 0], [7, 5]]), (0, 0, 255), 1)
    >>> int(c.y[0, 0]) > 0
    True
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence

import cv2
import numpy as np

__all__ = ["YuvCanvas", "bgr_to_yuv"]

_FONT = cv2.FONT_HERSHEY_SIMPLEX


@functools.lru_cache(maxsize=256)
def bgr_to_yuv(bgr: tuple[int, int, int]) -> tuple[int, int, int]:
    """BT.601 limited-range Y, U (Cb), V (Cr) of a BGR colour (0-255 each)."""
    b, g, r = (c / 255.0 for c in bgr)
    y = 16 + 65.481 * r + 128.553 * g + 24.966 * b
    u = 128 - 37.797 * r - 74.203 * g + 112.0 * b
    v = 128 + 112.0 * r - 93.786 * g - 18.214 * b
    return int(round(y)), int(round(u)), int(round(v))


class YuvCanvas:
    """Colour drawing on the three planes of a yuv420p picture, in place.

    Args:
        y: (height, width) luma plane.
        u, v: (height / 2, width / 2) chroma planes (Cb, Cr).

    The planes may be views with padded rows, such as those of a PyAV
    ``VideoFrame``; :meth:`from_buffer` takes the packed layout of
    ``VideoFrame.to_ndarray()`` instead.
    """

    def __init__(self, y: np.ndarray, u: np.ndarray, v: np.ndarray) -> None:
        h, w = y.shape
        if w % 2 or h % 2:
            raise ValueError(f"yuv420p picture size must be even, got {w}x{h}")
        if u.shape != (h // 2, w // 2) or v.shape != (h // 2, w // 2):
            raise ValueError(f"expected chroma planes of {w // 2}x{h // 2}, got {u.shape[::-1]} and {v.shape[::-1]}")
        self.width, self.height = w, h
        self.y, self.u, self.v = y, u, v

    @classmethod
    def from_buffer(cls, buf: np.ndarray, width: int, height: int) -> YuvCanvas:
        """Views on a packed (height * 3 / 2, width) yuv420p buffer.

        Raises:
            ValueError: The size is odd or the buffer does not match it.
        """
        if width % 2 or height % 2:
            raise ValueError(f"yuv420p picture size must be even, got {width}x{height}")
        if buf.shape != (height * 3 // 2, width):
            raise ValueError(f"expected a ({height * 3 // 2}, {width}) yuv420p buffer, got {buf.shape}")
        flat = buf.reshape(-1)
        n = width * height
        return cls(
            flat[:n].reshape(height, width),
            flat[n : n + n // 4].reshape(height // 2, width // 2),
            flat[n + n // 4 :].reshape(height // 2, width // 2),
        )

    def polylines(
        self,
        lines: Sequence[np.ndarray],
        bgr: tuple[int, int, int],
        thickness: int,
        closed: bool = False,
        factor: float = 1.0,
        simplify: float = 0.0,
    ) -> None:
        """Draw several polylines of one colour, each (K, 2) points in pixels times ``factor``.

        A line with fewer than two points or a non-finite one is skipped.
        ``simplify`` > 0 first drops the vertices that move a line by less
        than that many pixels (Douglas-Peucker): a trail of dozens of
        points a pixel apart is drawn as the same stroke, with a fraction
        of the anti-aliased joints, which are what make thick lines slow.
        """
        lines = [p for p in lines if len(p) >= 2]
        if not lines:
            return
        # All lines' points at once: one rounding for the lot, not one per line.
        pts = np.concatenate(lines).astype(np.float64, copy=False).reshape(-1, 2)
        ends = np.cumsum([len(p) for p in lines])
        finite = np.isfinite(pts).all(axis=1)
        if not finite.all():
            bad = np.add.reduceat(~finite, np.r_[0, ends[:-1]]) > 0
            lines = [p for p, b in zip(lines, bad, strict=True) if not b]
            if not lines:
                return
            pts = np.concatenate(lines).astype(np.float64, copy=False).reshape(-1, 2)
            ends = np.cumsum([len(p) for p in lines])
        if simplify > 0:
            lines = [
                cv2.approxPolyDP(p.astype(np.float32).reshape(-1, 1, 2) * np.float32(factor), simplify, closed).reshape(-1, 2)
                / factor
                if len(p) > 3
                else p
                for p in lines
            ]
            pts = np.concatenate(lines).astype(np.float64, copy=False).reshape(-1, 2)
            ends = np.cumsum([len(p) for p in lines])
        spans = list(zip([0, *ends[:-1].tolist()], ends.tolist(), strict=True))
        fixed = np.round(pts * (16 * factor)).astype(np.int32).reshape(-1, 1, 2)
        full = [fixed[i:j] for i, j in spans]
        fixed = np.round(pts * (8 * factor)).astype(np.int32).reshape(-1, 1, 2)
        half = [fixed[i:j] for i, j in spans]
        y, u, v = bgr_to_yuv(bgr)
        cv2.polylines(self.y, full, closed, y, thickness, cv2.LINE_AA, 4)
        t = max(1, thickness // 2)
        cv2.polylines(self.u, half, closed, u, t, cv2.LINE_8, 4)
        cv2.polylines(self.v, half, closed, v, t, cv2.LINE_8, 4)

    def polyline(self, points: np.ndarray, bgr: tuple[int, int, int], thickness: int, closed: bool = False) -> None:
        """Draw one polyline through (K, 2) points (pixels)."""
        self.polylines([np.asarray(points)], bgr, thickness, closed)

    def rect(self, x1: float, y1: float, x2: float, y2: float, bgr: tuple[int, int, int], filled: bool = False, thickness: int = 1) -> None:
        """Draw an axis-aligned rectangle (pixels); ``filled`` paints it solid."""
        if not all(map(math.isfinite, (x1, y1, x2, y2))):
            return
        y, u, v = bgr_to_yuv(bgr)
        t = -1 if filled else thickness
        cv2.rectangle(self.y, (int(x1), int(y1)), (int(x2), int(y2)), y, t)
        th = -1 if filled else max(1, thickness // 2)
        cv2.rectangle(self.u, (int(x1) // 2, int(y1) // 2), (int(x2) // 2, int(y2) // 2), u, th)
        cv2.rectangle(self.v, (int(x1) // 2, int(y1) // 2), (int(x2) // 2, int(y2) // 2), v, th)

    def cross(self, x: float, y: float, size: int, bgr: tuple[int, int, int], thickness: int) -> None:
        """Draw a ``+`` marker with a circle around it, centred at (x, y)."""
        if not (math.isfinite(x) and math.isfinite(y)):
            return
        self.polylines([np.array([[x - size, y], [x + size, y]]), np.array([[x, y - size], [x, y + size]])], bgr, thickness)
        yy, u, v = bgr_to_yuv(bgr)
        cv2.circle(self.y, (int(x), int(y)), size, yy, thickness, cv2.LINE_AA)
        cv2.circle(self.u, (int(x) // 2, int(y) // 2), size // 2, u, max(1, thickness // 2))
        cv2.circle(self.v, (int(x) // 2, int(y) // 2), size // 2, v, max(1, thickness // 2))

    def label(self, text: str, x: float, y: float, scale: float, bgr: tuple[int, int, int]) -> None:
        """White text on a box of colour ``bgr`` whose bottom-left corner is (x, y)."""
        if not text or not (math.isfinite(x) and math.isfinite(y)):
            return
        thick = max(1, int(round(scale * 1.5)))
        (w, h), base = cv2.getTextSize(text, _FONT, scale, thick)
        pad = max(1, int(round(2 * scale)))
        x = int(min(max(x, 0), self.width - w - 2 * pad))
        y = int(min(max(y, h + base + 2 * pad), self.height))
        dark = (int(bgr[0] * 0.55), int(bgr[1] * 0.55), int(bgr[2] * 0.55))
        self.rect(x, y - h - base - 2 * pad, x + w + 2 * pad, y, dark, filled=True)
        cv2.putText(self.y, text, (x + pad, y - base - pad), _FONT, scale, 235, thick, cv2.LINE_AA)
