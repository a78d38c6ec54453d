"""Boxes: the one IoU every stage and metric uses, axis-aligned and oriented.

Boxes are ``x1, y1, x2, y2`` in pixels (OpenCV convention). A box of zero
or negative area has zero area, and a pair that does not overlap has IoU 0,
the way py-motmetrics computes it, so threshold decisions agree with its
reference values. Oriented boxes (``cx, cy, length, width, angle``) have
their own IoU, of the rotated rectangles as polygons, and conversions to
and from four corners and to the axis-aligned hull.

Example:
    >>> import numpy as np
    >>> iou_matrix(np.array([[0, 0, 10, 10]]), np.array([[0, 0, 10, 10], [5, 0, 15, 10]])).round(3)
    array([[1.   , 0.333]])
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "iou_matrix",
    "xywh_to_xyxy",
    "wrap_angle",
    "corners_to_oriented",
    "oriented_to_corners",
    "oriented_to_axis",
    "oriented_intersection_matrix",
    "oriented_iou_matrix",
]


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


# -- oriented boxes -----------------------------------------------------------------
#
# Oriented boxes are ``cx, cy, length, width, angle`` in pixels and degrees, as
# :attr:`dtdata.types.Detections.oriented`: ``length >= width``, the angle of the
# long side from +x in (-90, 90], y down (so a positive angle turns clockwise on
# screen).


def wrap_angle(angle: np.ndarray | float) -> np.ndarray:
    """Angles in degrees of an undirected axis, brought into (-90, 90].

    Example:
        >>> wrap_angle(np.array([-90.0, 0.0, 100.0, 270.0])).tolist()
        [90.0, 0.0, -80.0, 90.0]
    """
    return 90.0 - (90.0 - np.asarray(angle, np.float64)) % 180.0


def corners_to_oriented(corners: np.ndarray) -> np.ndarray:
    """The smallest rotated rectangle around each four-corner polygon, (N, 4, 2) -> (N, 5).

    The corners may come in either turning order and need not form an exact
    rectangle (DOTA's quadrilaterals do not): the rectangle is the one of least
    area that holds them (:func:`cv2.minAreaRect`, as Ultralytics converts its
    labels). Polygons of another number of points, (N, K, 2), work alike.

    Example:
        >>> corners_to_oriented(np.array([[[0, 0], [20, 0], [20, 10], [0, 10]]])).round(3).tolist()
        [[10.0, 5.0, 20.0, 10.0, 0.0]]
    """
    import cv2

    c = np.asarray(corners, np.float64)
    c = c.reshape(len(c), -1, 2) if c.ndim == 3 else c.reshape(-1, 4, 2)
    out = np.zeros((len(c), 5))
    for i, quad in enumerate(c):
        origin = quad.mean(axis=0)
        rect = cv2.minAreaRect((quad - origin).astype(np.float32))
        p = cv2.boxPoints(rect).astype(np.float64)
        e0, e1 = p[1] - p[0], p[2] - p[1]
        n0, n1 = float(np.hypot(*e0)), float(np.hypot(*e1))
        long_edge = e0 if n0 >= n1 else e1
        out[i] = [
            origin[0] + rect[0][0],
            origin[1] + rect[0][1],
            max(n0, n1),
            min(n0, n1),
            np.degrees(np.arctan2(long_edge[1], long_edge[0])),
        ]
    out[:, 4] = wrap_angle(out[:, 4])
    return out


def oriented_to_corners(oriented: np.ndarray) -> np.ndarray:
    """The four corners of each oriented box, (N, 5) -> (N, 4, 2).

    With angle 0 the corners run top-left, top-right, bottom-right,
    bottom-left (clockwise on screen).

    Example:
        >>> oriented_to_corners(np.array([[10, 5, 20, 10, 0]])).tolist()
        [[[0.0, 0.0], [20.0, 0.0], [20.0, 10.0], [0.0, 10.0]]]
    """
    o = np.asarray(oriented, np.float64).reshape(-1, 5)
    a = np.radians(o[:, 4])
    cos, sin = np.cos(a), np.sin(a)
    u = np.stack([cos, sin], 1) * (o[:, 2:3] / 2)  # half the long side
    v = np.stack([-sin, cos], 1) * (o[:, 3:4] / 2)  # half the short side
    c = o[:, :2]
    return np.stack([c - u - v, c + u - v, c + u + v, c - u + v], 1)


def oriented_to_axis(oriented: np.ndarray) -> np.ndarray:
    """The axis-aligned hull ``x1, y1, x2, y2`` of each oriented box, (N, 5) -> (N, 4).

    Example:
        >>> oriented_to_axis(np.array([[0, 0, 2, 2, 45]])).round(3).tolist()
        [[-1.414, -1.414, 1.414, 1.414]]
    """
    o = np.asarray(oriented, np.float64).reshape(-1, 5)
    a = np.radians(o[:, 4])
    cos, sin = np.abs(np.cos(a)), np.abs(np.sin(a))
    ex = (cos * o[:, 2] + sin * o[:, 3]) / 2
    ey = (sin * o[:, 2] + cos * o[:, 3]) / 2
    return np.stack([o[:, 0] - ex, o[:, 1] - ey, o[:, 0] + ex, o[:, 1] + ey], 1)


def oriented_intersection_matrix(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pairwise area shared by oriented boxes ``a`` (N, 5) and ``b`` (M, 5), in px²: shape (N, M).

    Only pairs whose axis-aligned hulls overlap are intersected as polygons
    (:func:`cv2.intersectConvexConvex`), so a frame of a thousand boxes
    against a thousand costs about as many polygon clips as there are
    overlapping pairs.

    Example:
        >>> sq = np.array([[0, 0, 10, 10, 0.0]])
        >>> oriented_intersection_matrix(sq, sq + [5, 0, 0, 0, 0]).round(3).tolist()
        [[50.0]]
    """
    import cv2

    a = np.asarray(a, np.float64).reshape(-1, 5)
    b = np.asarray(b, np.float64).reshape(-1, 5)
    out = np.zeros((len(a), len(b)))
    if not len(a) or not len(b):
        return out
    ha, hb = oriented_to_axis(a), oriented_to_axis(b)
    overlap = (
        (np.minimum(ha[:, None, 2], hb[None, :, 2]) > np.maximum(ha[:, None, 0], hb[None, :, 0]))
        & (np.minimum(ha[:, None, 3], hb[None, :, 3]) > np.maximum(ha[:, None, 1], hb[None, :, 1]))
        & (a[:, None, 2] * a[:, None, 3] > 0)
        & (b[None, :, 2] * b[None, :, 3] > 0)
    )
    ca, cb = oriented_to_corners(a), oriented_to_corners(b)
    for i, j in zip(*np.nonzero(overlap), strict=True):
        origin = a[i, :2]  # clip near the origin: float32 keeps its digits there
        pa = (ca[i] - origin).astype(np.float32)
        pb = (cb[j] - origin).astype(np.float32)
        area, _ = cv2.intersectConvexConvex(pa, pb)
        out[i, j] = max(float(area), 0.0)
    return out


def oriented_iou_matrix(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pairwise IoU of oriented boxes ``a`` (N, 5) and ``b`` (M, 5): shape (N, M).

    The polygon counterpart of :func:`iou_matrix`: a box of zero area
    overlaps nothing, and a pair that does not overlap has IoU 0.

    Example:
        >>> square = np.array([[0, 0, 10, 10, 0.0]])
        >>> turned = np.array([[0, 0, 10, 10, 45.0]])
        >>> oriented_iou_matrix(square, np.concatenate([square, turned])).round(3)
        array([[1.   , 0.707]])
    """
    a = np.asarray(a, np.float64).reshape(-1, 5)
    b = np.asarray(b, np.float64).reshape(-1, 5)
    inter = oriented_intersection_matrix(a, b)
    union = (a[:, 2] * a[:, 3])[:, None] + (b[:, 2] * b[:, 3])[None, :] - inter
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(inter <= 0, 0.0, inter / np.where(union > 0, union, 1.0))
