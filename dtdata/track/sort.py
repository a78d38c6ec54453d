"""SORT: a Kalman filter per track and Hungarian matching on box overlap.

Each track's state is the box centre, width and height with their rates of
change (constant velocity), filtered with filterpy's ``KalmanFilter``.
Detections are matched to predicted boxes by intersection over union with
``scipy.optimize.linear_sum_assignment``. A track is confirmed after
``min_hits`` matched frames and deleted after ``max_age`` frames without a
match. Track ids start at 1 for every tracker instance.

Example:
    >>> tracker = SortTracker()
    >>> rows = tracker.update(detections)  # doctest: +SKIP
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from filterpy.kalman import KalmanFilter
from scipy.optimize import linear_sum_assignment

from dtdata.types import Detections

__all__ = ["SortTracker", "iou_matrix"]


def iou_matrix(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pairwise IoU of boxes ``x1, y1, x2, y2``: shape (len(a), len(b))."""
    a = np.asarray(a, dtype=np.float64).reshape(-1, 4)
    b = np.asarray(b, dtype=np.float64).reshape(-1, 4)
    x1 = np.maximum(a[:, None, 0], b[None, :, 0])
    y1 = np.maximum(a[:, None, 1], b[None, :, 1])
    x2 = np.minimum(a[:, None, 2], b[None, :, 2])
    y2 = np.minimum(a[:, None, 3], b[None, :, 3])
    inter = np.clip(x2 - x1, 0, None) * np.clip(y2 - y1, 0, None)
    area_a = (a[:, 2] - a[:, 0]) * (a[:, 3] - a[:, 1])
    area_b = (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1])
    union = area_a[:, None] + area_b[None, :] - inter
    return np.where(union > 0, inter / np.where(union > 0, union, 1), 0.0)


def _to_z(box: np.ndarray) -> np.ndarray:
    w, h = box[2] - box[0], box[3] - box[1]
    return np.array([box[0] + w / 2, box[1] + h / 2, w, h])


def _to_box(x: np.ndarray) -> np.ndarray:
    cx, cy, w, h = x[0], x[1], max(x[2], 1.0), max(x[3], 1.0)
    return np.array([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2])


@dataclass
class _Track:
    id: int
    kf: KalmanFilter
    hits: int = 1
    misses: int = 0
    confirmed: bool = False
    pending: list[tuple[int, int]] = field(default_factory=list)  # (frame, det index) before confirmation


def _new_filter(box: np.ndarray) -> KalmanFilter:
    kf = KalmanFilter(dim_x=8, dim_z=4)
    kf.F = np.eye(8)
    kf.F[:4, 4:] = np.eye(4)
    kf.H = np.eye(4, 8)
    kf.R = np.diag([1.0, 1.0, 4.0, 4.0])
    kf.P = np.diag([10.0, 10.0, 10.0, 10.0, 1e3, 1e3, 10.0, 10.0])
    kf.Q = np.diag([1.0, 1.0, 1.0, 1.0, 0.5, 0.5, 0.05, 0.05])
    kf.x[:4, 0] = _to_z(box)
    return kf


class SortTracker:
    """Online multi-object tracker (SORT) over per-frame detections.

    Args:
        iou_threshold: Smallest IoU between a prediction and a detection
            for them to be matched.
        max_age: Frames a track survives without a matched detection.
        min_hits: Matched frames before a track is confirmed and reported.
    """

    def __init__(self, iou_threshold: float = 0.1, max_age: int = 10, min_hits: int = 3) -> None:
        self.iou_threshold = iou_threshold
        self.max_age = max_age
        self.min_hits = min_hits
        self._tracks: list[_Track] = []
        self._next_id = 1
        self._pending_boxes: dict[tuple[int, int], tuple[np.ndarray, float]] = {}

    def update(self, dets: Detections) -> list[tuple[int, int, np.ndarray, float]]:
        """Advance one frame.

        Returns:
            ``(frame, track id, box, score)`` for every detection assigned to
            a confirmed track, including the detections a track collected
            before it was confirmed (reported when it is confirmed).
        """
        for t in self._tracks:
            t.kf.predict()
        preds = np.array([_to_box(t.kf.x[:, 0]) for t in self._tracks]).reshape(-1, 4)
        matches: list[tuple[int, int]] = []
        unmatched_dets = set(range(len(dets)))
        if len(self._tracks) and len(dets):
            iou = iou_matrix(preds, dets.boxes)
            rows, cols = linear_sum_assignment(-iou)
            for r, c in zip(rows, cols, strict=True):
                if iou[r, c] >= self.iou_threshold:
                    matches.append((r, c))
                    unmatched_dets.discard(c)
        matched_tracks = {r for r, _ in matches}
        out: list[tuple[int, int, np.ndarray, float]] = []
        for r, c in matches:
            t = self._tracks[r]
            t.kf.update(_to_z(dets.boxes[c]))
            t.hits += 1
            t.misses = 0
            box, score = dets.boxes[c].copy(), float(dets.scores[c])
            if t.confirmed:
                out.append((dets.frame, t.id, box, score))
            else:
                t.pending.append((dets.frame, c))
                self._pending_boxes[(t.id, dets.frame)] = (box, score)
                if t.hits >= self.min_hits:
                    t.confirmed = True
                    for f, _ in t.pending:
                        b, s = self._pending_boxes.pop((t.id, f))
                        out.append((f, t.id, b, s))
                    t.pending.clear()
        for i, t in enumerate(self._tracks):
            if i not in matched_tracks:
                t.misses += 1
                if not t.confirmed:
                    t.misses = self.max_age + 1  # tentative tracks die at the first miss
        for t in self._tracks:
            if t.misses > self.max_age and not t.confirmed:
                for f, _ in t.pending:
                    self._pending_boxes.pop((t.id, f), None)
        self._tracks = [t for t in self._tracks if t.misses <= self.max_age]
        for c in sorted(unmatched_dets):
            t = _Track(id=self._next_id, kf=_new_filter(dets.boxes[c]))
            self._next_id += 1
            t.pending.append((dets.frame, c))
            self._pending_boxes[(t.id, dets.frame)] = (dets.boxes[c].copy(), float(dets.scores[c]))
            if self.min_hits <= 1:
                t.confirmed = True
                b, s = self._pending_boxes.pop((t.id, dets.frame))
                out.append((dets.frame, t.id, b, s))
                t.pending.clear()
            self._tracks.append(t)
        return out
