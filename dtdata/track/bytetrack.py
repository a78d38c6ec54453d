"""ByteTrack: associate every detection box, the low-score ones in a second pass.

Zhang et al. (ECCV 2022). Detections are split by score. First, all tracks
are matched to the high-score detections (``score >= high_score``) by IoU.
Then the tracks that were seen in the previous frame and are still
unmatched are matched to the low-score detections (``low_score <= score <
high_score``) with the stricter ``second_iou_threshold``: a vehicle that is
partly hidden or merged with its neighbour gives a weak box, and that box
keeps its track alive instead of starting a new one. Only high-score
detections start tracks. Kalman prediction and the life cycle are those of
:mod:`dtdata.track.base`.

For the built-in motion detector, the score is the share of the box covered
by foreground: a low score means a ragged or merged blob.

Example:
    >>> tracker = ByteTracker(high_score=0.6)
    >>> rows = tracker.update(detections)  # doctest: +SKIP
"""

from __future__ import annotations

import numpy as np

from dtdata.track.base import GroundMap, Tracker
from dtdata.types import Detections

__all__ = ["ByteTracker"]


class ByteTracker(Tracker):
    """Two-pass association with low-score detections (ByteTrack).

    Args:
        iou_threshold: Smallest IoU for the first pass (high-score boxes).
        max_age: Frames a confirmed track survives without a match.
        min_hits: Matched frames in a row before a track is confirmed.
        high_score: Detections at or above this score are "high": matched
            first and able to start tracks.
        low_score: Detections below this score are dropped.
        second_iou_threshold: Smallest IoU for matching low-score boxes.
        gate_m: Optional ground gate in metres (needs ``to_ground``).
        to_ground: Reference pixels -> ground metres.
        merge_fragments: Merge pieces of one tracked vehicle (see
            :class:`~dtdata.track.base.Tracker`).
    """

    name = "bytetrack"

    def __init__(
        self,
        iou_threshold: float = 0.1,
        max_age: int = 10,
        min_hits: int = 3,
        high_score: float = 0.3,
        low_score: float = 0.1,
        second_iou_threshold: float = 0.3,
        gate_m: float | None = None,
        to_ground: GroundMap | None = None,
        merge_fragments: bool = True,
    ) -> None:
        super().__init__(iou_threshold, max_age, min_hits, high_score, gate_m, to_ground, merge_fragments=merge_fragments)
        self.high_score = float(high_score)
        self.low_score = float(low_score)
        self.second_iou_threshold = float(second_iou_threshold)

    def associate(self, dets: Detections, image: np.ndarray | None) -> tuple[list[tuple[int, int]], np.ndarray]:
        preds = self.kf.boxes()
        s = dets.scores
        high = np.flatnonzero(s >= self.high_score)
        low = np.flatnonzero((s >= self.low_score) & (s < self.high_score))
        matches = self.iou_match(np.arange(len(self.tracks)), high, preds, dets.boxes, self.iou_threshold)
        done = {t for t, _ in matches}
        recent = np.array(
            [i for i, t in enumerate(self.tracks) if i not in done and t.confirmed and t.misses == 0], np.int64
        )
        matches += self.iou_match(recent, low, preds, dets.boxes, self.second_iou_threshold)
        return matches, s >= self.high_score
