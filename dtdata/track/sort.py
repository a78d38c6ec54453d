"""SORT: a Kalman filter per track and Hungarian matching on box overlap.

Bewley et al. (2016). Each track's box (centre, size and their rates) is
predicted with a constant-velocity Kalman filter (:mod:`dtdata.track.kalman`)
and matched to this frame's detections by IoU with
``scipy.optimize.linear_sum_assignment``; pairs below ``iou_threshold``
never match. Every unmatched detection starts a track. Life cycle (birth,
``min_hits``, ``max_age``) as in :mod:`dtdata.track.base`.

Example:
    >>> tracker = SortTracker()
    >>> rows = tracker.update(detections)  # doctest: +SKIP
"""

from __future__ import annotations

import numpy as np

from dtdata.track.base import GroundMap, Tracker
from dtdata.types import Detections

__all__ = ["SortTracker"]


class SortTracker(Tracker):
    """Online multi-object tracker (SORT) over per-frame detections.

    Args:
        iou_threshold: Smallest IoU between a prediction and a detection
            for them to be matched.
        max_age: Frames a track survives without a matched detection.
        min_hits: Matched frames before a track is confirmed and reported.
        gate_m: Optional ground gate in metres (needs ``to_ground``).
        to_ground: Reference pixels -> ground metres.
        merge_fragments: Merge pieces of one tracked vehicle (see
            :class:`~dtdata.track.base.Tracker`).
    """

    name = "sort"

    def __init__(
        self,
        iou_threshold: float = 0.1,
        max_age: int = 10,
        min_hits: int = 3,
        gate_m: float | None = None,
        to_ground: GroundMap | None = None,
        merge_fragments: bool = True,
    ) -> None:
        super().__init__(iou_threshold, max_age, min_hits, gate_m=gate_m, to_ground=to_ground, merge_fragments=merge_fragments)

    def associate(self, dets: Detections, image: np.ndarray | None) -> tuple[list[tuple[int, int]], np.ndarray]:
        preds = self.kf.boxes()
        matches = self.iou_match(
            np.arange(len(self.tracks)), np.arange(len(dets)), preds, dets.boxes, self.iou_threshold
        )
        return matches, np.ones(len(dets), bool)
