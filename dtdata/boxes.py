"""Axis-aligned boxes: the one IoU every stage and metric uses.

Boxes are ``x1, y1, x2, y2`` in pixels (OpenCV convention). A box of zero
or negative area has zero area, and a pair that does not overlap has IoU 0,
the way py-motmetrics computes it, so threshold decisions agree with its
reference values.

Example:
    >>> import numpy as np
    >>> iou_matrix(np.array([[0, 0, 10, 10]]), np.array([[0, 0, 10, 10], [5, 0, 15, 10]])).round(3)
    array([[1.   , 0.333]])
"""

from __future__ import annotations

import numpy as np

__all__ = ["iou_matrix", "xywh_to_xyxy"]


def iou_matrix(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pairwise IoU of boxes ``a`` (N, 4) and ``b`` (M, 4), both ``x1, y1, x2, y2``: shape (N, M)."""
    a = np.asarray(a, np.float64).reshape(-1, 4)[:, None, :]
    b = np.asarray(b, np.float64).reshape(-1, 4)[None, :, :]
    i_size = np.maximum(np.minimum(a[..., 2:], b[..., 2:]) - np.maximum(a[..., :2], b[..., :2]), 0)
    inter = i_size[..., 0] * i_size[..., 1]
    size_a = np.maximum(a[..., 2:] - a[..., :2], 0)
    size_b = np.maximum(b[..., 2:] - b[..., :2], 0)
    union = size_a[..., 0] * size_a[..., 1] + size_b[..., 0] * size_b[..., 1] - inter
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(inter == 0, 0.0, inter / np.where(union > 0, union, 1.0))


def xywh_to_xyxy(boxes: np.ndarray) -> np.ndarray:
    """Boxes ``left, top, width, height`` (N, 4) as ``x1, y1, x2, y2``."""
    b = np.asarray(boxes, np.float64).reshape(-1, 4)
    return np.stack([b[:, 0], b[:, 1], b[:, 0] + b[:, 2], b[:, 1] + b[:, 3]], 1)
