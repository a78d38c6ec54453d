"""Stabilisation: register every frame to the flight's reference frame.

Corner features found once in the reference frame are followed into each
frame with pyramidal Lucas-Kanade optical flow, starting from the previous
frame's transform, and a RANSAC homography maps the frame onto the
reference. Each frame is tied to the reference itself, not only to its
neighbour, so errors do not accumulate into drift. The work is done at
reduced resolution and scaled back to full-resolution pixels.

Example:
    >>> reg = Registrar(reference_bgr)  # doctest: +SKIP
    >>> t = reg.register(frame_bgr, index=1)  # doctest: +SKIP
    >>> t.H  # frame pixels -> reference pixels  # doctest: +SKIP
"""

from __future__ import annotations

import logging

import cv2
import numpy as np

from dtdata.types import FrameTransform

__all__ = ["Registrar", "identity_transform"]

log = logging.getLogger(__name__)

_MIN_INLIERS = 12
_MAX_ERROR_PX = 3.0


def identity_transform(frame: int) -> FrameTransform:
    """The transform of a frame that needs no registration."""
    return FrameTransform(frame=frame, H=np.eye(3), inliers=0, error_px=0.0, ok=True)


class Registrar:
    """Registers frames of one flight to its reference frame.

    Args:
        reference: The reference frame, BGR uint8.
        max_width_px: Registration runs on frames scaled down to this width.
        max_features: Corner features taken in the reference frame.
        ransac_px: RANSAC inlier threshold in full-resolution pixels.
        mask: Optional uint8 mask of the reference (non-zero = usable for
            features), e.g. to exclude the road where vehicles move.
    """

    def __init__(
        self,
        reference: np.ndarray,
        max_width_px: int = 960,
        max_features: int = 800,
        ransac_px: float = 2.0,
        mask: np.ndarray | None = None,
    ) -> None:
        h, w = reference.shape[:2]
        self.scale = min(1.0, max_width_px / float(w))
        self.ransac_px = ransac_px
        self._ref = self._grey(reference)
        small_mask = None
        if mask is not None:
            small_mask = cv2.resize(mask, self._ref.shape[::-1], interpolation=cv2.INTER_NEAREST)
        pts = cv2.goodFeaturesToTrack(
            self._ref,
            maxCorners=max_features,
            qualityLevel=0.005,
            minDistance=max(4, int(self._ref.shape[1] / 120)),
            mask=small_mask,
            blockSize=7,
        )
        self._ref_pts = (
            pts.reshape(-1, 2).astype(np.float32) if pts is not None else np.zeros((0, 2), np.float32)
        )
        self._last = np.eye(3)  # frame(small) -> reference(small)
        log.debug("registrar: %d reference features at scale %.3f", len(self._ref_pts), self.scale)

    def _grey(self, bgr: np.ndarray) -> np.ndarray:
        grey = cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)
        if self.scale < 1.0:
            grey = cv2.resize(grey, None, fx=self.scale, fy=self.scale, interpolation=cv2.INTER_AREA)
        return grey

    def _to_full(self, h_small: np.ndarray) -> np.ndarray:
        s = np.diag([self.scale, self.scale, 1.0])
        return np.linalg.inv(s) @ h_small @ s

    def register(self, frame: np.ndarray, index: int) -> FrameTransform:
        """Register one frame (BGR) and return its transform to the reference."""
        if len(self._ref_pts) < _MIN_INLIERS:
            return FrameTransform(index, self._to_full(self._last), 0, float("nan"), ok=False)
        cur = self._grey(frame)
        ref_pts = self._ref_pts.reshape(-1, 1, 2)
        guess = cv2.perspectiveTransform(ref_pts.astype(np.float64), np.linalg.inv(self._last))
        guess = guess.astype(np.float32)
        lk = {"winSize": (21, 21), "maxLevel": 3}
        crit = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.01)
        nxt, st, _ = cv2.calcOpticalFlowPyrLK(
            self._ref, cur, ref_pts, guess.copy(), flags=cv2.OPTFLOW_USE_INITIAL_FLOW, criteria=crit, **lk
        )
        back, st2, _ = cv2.calcOpticalFlowPyrLK(
            cur, self._ref, nxt, ref_pts.copy(), flags=cv2.OPTFLOW_USE_INITIAL_FLOW, criteria=crit, **lk
        )
        fb = np.linalg.norm((back - ref_pts).reshape(-1, 2), axis=1)
        good = (st.ravel() == 1) & (st2.ravel() == 1) & (fb < 1.0)
        src, dst = nxt.reshape(-1, 2)[good], ref_pts.reshape(-1, 2)[good]
        if len(src) < _MIN_INLIERS:
            return self._failed(index, len(src))
        thr = max(0.5, self.ransac_px * self.scale)
        H, inl = cv2.findHomography(src, dst, cv2.RANSAC, thr, maxIters=2000, confidence=0.995)
        if H is None:
            return self._failed(index, 0)
        inl = inl.ravel().astype(bool)
        proj = cv2.perspectiveTransform(src[inl].reshape(-1, 1, 2).astype(np.float64), H).reshape(-1, 2)
        err = float(np.median(np.linalg.norm(proj - dst[inl], axis=1))) / self.scale
        n = int(inl.sum())
        if n < _MIN_INLIERS or err > _MAX_ERROR_PX:
            return self._failed(index, n, err)
        self._last = H
        return FrameTransform(index, self._to_full(H), n, err, ok=True)

    def _failed(self, index: int, inliers: int, err: float = float("nan")) -> FrameTransform:
        log.warning("frame %d: registration degraded (%d inliers); keeping last transform", index, inliers)
        return FrameTransform(index, self._to_full(self._last), inliers, err, ok=False)
