"""The one IoU: the value every detector metric, tracker and tracking score uses."""

from __future__ import annotations

import numpy as np

from dtdata.boxes import iou_matrix, xywh_to_xyxy


def test_iou_of_overlapping_touching_and_disjoint_boxes() -> None:
    a = np.array([[0, 0, 10, 10]])
    b = np.array([[0, 0, 10, 10], [5, 0, 15, 10], [10, 0, 20, 10], [20, 20, 25, 25], [2, 2, 4, 4]])
    # Half overlap: 50 / (100 + 100 - 50); a box inside another: its area over the larger one.
    np.testing.assert_allclose(iou_matrix(a, b), [[1.0, 50 / 150, 0.0, 0.0, 4 / 100]])
    assert iou_matrix(a, b).shape == (1, 5) and iou_matrix(b, a).shape == (5, 1)


def test_degenerate_boxes_give_zero_not_nan() -> None:
    # A zero-area box (a point or a line) and an inverted one overlap nothing.
    boxes = np.array([[3, 3, 3, 3], [0, 5, 10, 5], [10, 10, 0, 0]])
    iou = iou_matrix(boxes, np.array([[0, 0, 10, 10]]))
    assert np.isfinite(iou).all() and (iou == 0).all()
    assert iou_matrix(np.zeros((0, 4)), np.zeros((3, 4))).shape == (0, 3)


def test_xywh_boxes_convert_to_corners() -> None:
    np.testing.assert_allclose(xywh_to_xyxy(np.array([[1, 2, 3, 4]])), [[1, 2, 4, 6]])
