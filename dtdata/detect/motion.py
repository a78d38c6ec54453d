"""The built-in weight-free detector: a background model plus blobs.

The background is the per-pixel median of frames sampled across the flight,
in reference pixels (frames are stabilised first), so camera drift does not
smear it and vehicles that pass a pixel quickly vanish from it. A frame's
foreground is where it differs from the background by more than a
threshold in any colour channel; connected blobs of foreground become boxes.

Example:
    >>> det = MotionDetector(background)  # doctest: +SKIP
    >>> d = det.detect(reference_aligned_frame, index=12)  # doctest: +SKIP
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

from dtdata.types import Detections

__all__ = ["MotionDetector", "median_background"]

# Rows per strip when taking the median, to bound memory on 4K frames.
_STRIP_ROWS = 64


def median_background(frames: Sequence[np.ndarray]) -> np.ndarray:
    """Per-pixel median of frames (same shape, uint8), computed strip by strip."""
    if not frames:
        raise ValueError("median_background: expected at least one frame")
    stack = np.stack(frames, axis=0)
    out = np.empty(stack.shape[1:], dtype=np.uint8)
    for r in range(0, stack.shape[1], _STRIP_ROWS):
        out[r : r + _STRIP_ROWS] = np.median(stack[:, r : r + _STRIP_ROWS], axis=0).astype(np.uint8)
    return out


class MotionDetector:
    """Finds vehicles as blobs that differ from a median background.

    Args:
        background: Background image in reference pixels (BGR uint8).
        threshold: Grey-level difference (0-255) that counts as foreground.
        min_area_px: Smallest blob area kept, in pixels.
        max_area_fraction: Largest blob area kept, as a fraction of the frame.
        morph_kernel_px: Size of the opening that removes speckle noise.
        roi_mask: Optional uint8 mask in reference pixels (non-zero = inside).
    """

    def __init__(
        self,
        background: np.ndarray,
        threshold: float = 30.0,
        min_area_px: float = 60.0,
        max_area_fraction: float = 0.05,
        morph_kernel_px: int = 3,
        roi_mask: np.ndarray | None = None,
    ) -> None:
        self.background = background.astype(np.int16)
        self.threshold = threshold
        self.min_area_px = min_area_px
        h, w = background.shape[:2]
        self.max_area_px = max_area_fraction * h * w
        k = max(1, int(morph_kernel_px))
        self._open = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k))
        c = max(3, k)
        self._close = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (c, c))
        self.roi_mask = roi_mask

    def foreground(self, frame_ref: np.ndarray, valid: np.ndarray | None = None) -> np.ndarray:
        """Binary foreground mask (uint8 0/255) of a reference-aligned frame."""
        diff = np.abs(frame_ref.astype(np.int16) - self.background).max(axis=2)
        mask = (diff > self.threshold).astype(np.uint8) * 255
        if valid is not None:
            mask &= valid
        if self.roi_mask is not None:
            mask &= self.roi_mask
        mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, self._open)
        mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, self._close)
        return mask

    def detect(
        self, frame_ref: np.ndarray, index: int, valid: np.ndarray | None = None
    ) -> Detections:
        """Detect vehicles in one reference-aligned frame.

        Args:
            frame_ref: The frame warped into reference pixels (BGR uint8).
            index: Its frame index.
            valid: Optional uint8 mask of pixels that the warped frame covers.

        Returns:
            Detections in reference pixels; the score is the share of the
            box covered by foreground.
        """
        mask = self.foreground(frame_ref, valid)
        n, _, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
        if n <= 1:
            return Detections.empty(index, space="reference")
        st = stats[1:]
        area = st[:, cv2.CC_STAT_AREA].astype(np.float64)
        keep = (area >= self.min_area_px) & (area <= self.max_area_px)
        st, area = st[keep], area[keep]
        x, y = st[:, cv2.CC_STAT_LEFT], st[:, cv2.CC_STAT_TOP]
        w, h = st[:, cv2.CC_STAT_WIDTH], st[:, cv2.CC_STAT_HEIGHT]
        boxes = np.stack([x, y, x + w, y + h], axis=1).astype(np.float64)
        scores = np.clip(area / np.maximum(w * h, 1), 0.0, 1.0)
        return Detections(frame=index, boxes=boxes, scores=scores, space="reference")
