"""From the learned detector's output to oriented boxes (numpy; shared by inference and training).

The model (:mod:`dtdata.detect.learned.model`) writes, per output cell of
``stride`` input pixels, a centre likelihood, class probabilities, the log
size, the doubled-angle direction and the sub-cell offset. A vehicle is a
local maximum of the centre likelihood (3x3) at or above the score
threshold; its box is read off the other channels at that cell.

Example:
    >>> import numpy as np
    >>> heads = np.zeros((1, 12, 8, 8), np.float32)
    >>> heads[0, 0, 3, 4] = 0.9; heads[0, 1, 3, 4] = 1.0   # heat, class 0
    >>> heads[0, 6:8, 3, 4] = np.log([6.0, 3.0])            # length, width in cells
    >>> heads[0, 8, 3, 4] = 1.0                              # cos 2θ = 1: along x
    >>> heads[0, 10:12, 3, 4] = 0.5                          # centre of the cell
    >>> boxes, scores, classes = decode_heads(heads[0], num_classes=5, stride=4, score_threshold=0.3)
    >>> boxes.round(1).tolist(), scores.round(2).tolist(), classes.tolist()
    ([[17.5, 11.5, 24.0, 12.0, 0.0]], [0.9], [0])
"""

from __future__ import annotations

import cv2
import numpy as np

__all__ = ["decode_heads", "suppress"]


def decode_heads(
    heads: np.ndarray, num_classes: int, stride: int, score_threshold: float, max_boxes: int = 5000
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Oriented boxes ``cx, cy, length, width, angle`` (input pixels, degrees), scores and classes.

    Args:
        heads: ``(7 + K, H, W)``: one image's output.
        num_classes: K.
        stride: Input pixels per output cell.
        score_threshold: Smallest centre likelihood kept.
        max_boxes: At most this many boxes, best first.

    Pixel centres are at integers: the cell ``(i, j)`` with offset
    ``(0.5, 0.5)`` has its centre at input pixel ``((j + 0.5) * stride - 0.5, ...)``.
    """
    k = int(num_classes)
    if heads.ndim != 3 or heads.shape[0] != 7 + k:
        raise ValueError(f"expected heads of shape ({7 + k}, H, W), got {tuple(heads.shape)}")
    heat = np.ascontiguousarray(heads[0], np.float32)
    peak = cv2.dilate(heat, np.ones((3, 3), np.uint8))
    ys, xs = np.nonzero((heat >= peak) & (heat >= score_threshold))
    scores = heat[ys, xs].astype(np.float64)
    order = np.argsort(-scores, kind="stable")[:max_boxes]
    ys, xs, scores = ys[order], xs[order], scores[order]
    cls = heads[1 : 1 + k, ys, xs].argmax(axis=0) if len(ys) else np.zeros(0, np.int64)
    rest = heads[1 + k :, ys, xs].astype(np.float64)
    length = np.exp(np.clip(rest[0], -3, 6)) * stride
    width = np.exp(np.clip(rest[1], -3, 6)) * stride
    angle = np.degrees(0.5 * np.arctan2(rest[3], rest[2]))
    cx = (xs + rest[4]) * stride - 0.5
    cy = (ys + rest[5]) * stride - 0.5
    swap = width > length
    length, width = np.where(swap, width, length), np.where(swap, length, width)
    angle = np.where(swap, angle + 90.0, angle)
    angle = (angle + 90.0) % 180.0 - 90.0
    angle = np.where(angle <= -90.0, angle + 180.0, angle)
    boxes = np.stack([cx, cy, length, width, angle], axis=1).reshape(-1, 5)
    return boxes, scores, np.asarray(cls, np.int64)


def suppress(boxes: np.ndarray, scores: np.ndarray, overlap: float = 0.5) -> np.ndarray:
    """Indices kept by greedy suppression of boxes whose centre lies inside a better box.

    Peaks of one long vehicle (a bus, a truck) can come out twice; a box
    whose centre falls in the inner ``overlap`` part of a higher-scored box
    is dropped. Neighbours parked side by side keep both boxes.
    """
    order = np.argsort(-scores, kind="stable")
    if not len(order):
        return np.zeros(0, np.int64)
    rad = np.radians(boxes[:, 4])
    u = np.stack([np.cos(rad), np.sin(rad)], axis=1)
    half_len = overlap * boxes[:, 2] / 2 + 1e-9
    half_wid = overlap * boxes[:, 3] / 2 + 1e-9
    # Each candidate is tested against the boxes kept so far, all at once (memory grows with them only).
    keep = np.zeros(len(order), np.int64)
    k = 0
    for i in order:
        j = keep[:k]
        d = boxes[i, :2] - boxes[j, :2]
        along = np.abs(d[:, 0] * u[j, 0] + d[:, 1] * u[j, 1])
        across = np.abs(-d[:, 0] * u[j, 1] + d[:, 1] * u[j, 0])
        if not ((along < half_len[j]) & (across < half_wid[j])).any():
            keep[k] = i
            k += 1
    return keep[:k]
