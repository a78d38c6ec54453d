"""Pure geometry of warping frames and boxes between frame pixels, reference pixels and reduced pictures."""

from __future__ import annotations

import functools

import cv2
import numpy as np

from dtdata.types import FrameTransform
from dtdata.video.decode import (
    VideoInfo,
)


def scaled_size(info: VideoInfo, scale: float) -> tuple[int, int]:
    """Frame size at a processing scale (width, height), at least 16 px each."""
    return max(16, int(round(info.width * scale))), max(16, int(round(info.height * scale)))


def scale_matrix(small: tuple[int, int], full: tuple[int, int]) -> np.ndarray:
    """Full-resolution pixels -> pixels of a reduced picture (pixel centres kept aligned)."""
    sx, sy = small[0] / full[0], small[1] / full[1]
    return np.array([[sx, 0.0, (sx - 1.0) / 2.0], [0.0, sy, (sy - 1.0) / 2.0], [0.0, 0.0, 1.0]])


def warp(img: np.ndarray, t: FrameTransform, size: tuple[int, int]) -> np.ndarray:
    if np.allclose(t.H, np.eye(3)):
        return img
    return cv2.warpPerspective(img, t.H, size, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


def warp_scaled(img: np.ndarray, t: FrameTransform, S: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """A frame already reduced by ``S`` warped into the reference frame reduced by ``S``."""
    if np.allclose(t.H, np.eye(3)):
        return img
    M = S @ t.H @ np.linalg.inv(S)
    return cv2.warpPerspective(img, M, size, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


def valid_mask_scaled(t: FrameTransform, S: np.ndarray, size: tuple[int, int]) -> np.ndarray | None:
    """:func:`valid_mask` of a frame reduced by ``S``."""
    if np.allclose(t.H, np.eye(3)):
        return None
    return valid_mask(FrameTransform(t.frame, S @ t.H @ np.linalg.inv(S), t.inliers, t.error_px, t.ok), size)


@functools.lru_cache(maxsize=4)
def _ones(size: tuple[int, int]) -> np.ndarray:
    """A read-only all-255 uint8 picture of ``size`` (width, height), made once per size."""
    ones = np.full((size[1], size[0]), 255, np.uint8)
    ones.flags.writeable = False
    return ones


def valid_mask(t: FrameTransform, size: tuple[int, int]) -> np.ndarray | None:
    if np.allclose(t.H, np.eye(3)):
        return None
    m = cv2.warpPerspective(_ones(size), t.H, size, flags=cv2.INTER_NEAREST, borderValue=0)
    return cv2.erode(m, np.ones((5, 5), np.uint8))


def box_to_frame(box: np.ndarray, H: np.ndarray) -> np.ndarray:
    corners = np.array([[box[0], box[1]], [box[2], box[1]], [box[2], box[3]], [box[0], box[3]]])
    p = cv2.perspectiveTransform(corners.reshape(-1, 1, 2), np.linalg.inv(H)).reshape(-1, 2)
    return np.array([p[:, 0].min(), p[:, 1].min(), p[:, 0].max(), p[:, 1].max()])
