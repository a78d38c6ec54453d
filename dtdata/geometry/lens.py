"""Lens distortion: camera intrinsics and OpenCV distortion coefficients.

A wide drone lens bends straight lines near the frame's corners by several
pixels, which no homography can follow. With a lens model in the recipe,
image points (GCP pixels, vehicle anchors) are undistorted before the
ground homography, so the homography maps ideal pinhole pixels to metres;
points going the other way (ground to reference pixels) are distorted
again so that ``uRef``/``vRef`` stay pixels of the reference frame as the
video shows it.

Coefficients follow OpenCV's order ``k1, k2, p1, p2[, k3[, k4, k5, k6[, s1,
s2, s3, s4[, tau_x, tau_y]]]]``: 4, 5, 8, 12 or 14 numbers.

Example:
    >>> lens = Lens.from_values(1000.0, 1000.0, 959.5, 539.5, [-0.1, 0.01, 0.0, 0.0])
    >>> p = lens.distort([[100.0, 100.0]])
    >>> bool(abs(lens.undistort(p) - [[100.0, 100.0]]).max() < 1e-6)
    True
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

__all__ = ["Lens", "DISTORTION_COUNTS"]

#: Numbers of distortion coefficients OpenCV accepts.
DISTORTION_COUNTS = (4, 5, 8, 12, 14)


@dataclass(frozen=True, eq=False)
class Lens:
    """Pinhole intrinsics and distortion coefficients of the video's camera.

    Attributes:
        K: 3x3 intrinsic matrix (pixels).
        dist: Distortion coefficients in OpenCV order.
    """

    K: np.ndarray
    dist: np.ndarray

    @classmethod
    def from_values(
        cls, fx: float, fy: float, cx: float, cy: float, distortion: Sequence[float]
    ) -> Lens:
        """A lens from focal lengths and principal point (pixels) and coefficients.

        Raises:
            ValueError: The number of coefficients is not one OpenCV accepts.
        """
        d = np.asarray(distortion, dtype=np.float64).ravel()
        if len(d) not in DISTORTION_COUNTS:
            raise ValueError(
                f"expected 4, 5, 8, 12 or 14 distortion coefficients (OpenCV order k1, k2, p1, p2"
                f"[, k3[, k4, k5, k6[, s1..s4[, tau_x, tau_y]]]]), got {len(d)}"
            )
        K = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
        return cls(K, d)

    @property
    def focal_px(self) -> float:
        """Mean focal length in pixels."""
        return float((self.K[0, 0] + self.K[1, 1]) / 2)

    def undistort(self, points: np.ndarray | Sequence[Sequence[float]]) -> np.ndarray:
        """Ideal pinhole pixels (N, 2) of distorted image pixels (N, 2)."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 1, 2)
        if p.size == 0:
            return np.zeros((0, 2))
        out = cv2.undistortPoints(p, self.K, self.dist, None, self.K).reshape(-1, 2)
        # OpenCV stops after a few fixed-point steps; polish until the points
        # distort back onto the observed pixels.
        obs = p.reshape(-1, 2)
        for _ in range(20):
            step = obs - self.distort(out)
            out = out + step
            if np.abs(step).max() < 1e-6:
                break
        return out

    def distort(self, points: np.ndarray | Sequence[Sequence[float]]) -> np.ndarray:
        """Distorted image pixels (N, 2) of ideal pinhole pixels (N, 2)."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        if p.size == 0:
            return np.zeros((0, 2))
        rays = np.c_[p, np.ones(len(p))] @ np.linalg.inv(self.K).T
        z = np.zeros(3)
        out, _ = cv2.projectPoints(rays.reshape(-1, 1, 3), z, z, self.K, self.dist)
        return out.reshape(-1, 2)
