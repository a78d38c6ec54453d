"""A DeepSORT-style tracker: Kalman gating plus appearance.

Wojke et al. (2017), with two simplifications that later work (StrongSORT)
found to help: one global assignment instead of the matching cascade, and a
moving average of each track's appearance instead of a gallery.

First, confirmed tracks are matched to detections on the cost
``appearance_weight * cosine distance + (1 - appearance_weight) * d2 /
gate``, where ``d2`` is the squared Mahalanobis distance of the detection
to the track's Kalman prediction (centre and size) and ``gate`` is the 95 %
chi-square bound for 4 degrees of freedom (9.49): pairs beyond that gate, or
with a cosine distance above ``max_appearance_distance``, never match.
Then the remaining tentative tracks, and confirmed ones that were seen in
the previous frame, are matched to the remaining detections by IoU, as in
SORT; a track lost for longer can only be found again by its appearance,
so it is not handed to a different vehicle that appears where it was
heading.

Appearance comes from :class:`~dtdata.track.appearance.ColorTexture`
(OpenCV colour and texture histograms) or from an ONNX re-id model named by
``reid_model``. Without an image (``update(dets)`` only) the tracker falls
back to Kalman gating and IoU.

Example:
    >>> tracker = DeepSortTracker(appearance_weight=0.5)
    >>> rows = tracker.update(detections, image=frame_in_reference_pixels)  # doctest: +SKIP
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dtdata.track.appearance import ColorTexture, OnnxReid
from dtdata.track.base import GroundMap, Tracker, assign
from dtdata.types import Detections

__all__ = ["DeepSortTracker", "CHI2_95_4DOF"]

#: 95 % quantile of the chi-square distribution with 4 degrees of freedom.
CHI2_95_4DOF = 9.4877


class DeepSortTracker(Tracker):
    """Mahalanobis-gated, appearance-aware tracker.

    Args:
        iou_threshold: Smallest IoU in the second (IoU) pass.
        max_age: Frames a confirmed track survives without a match.
        min_hits: Matched frames in a row before a track is confirmed.
        appearance_weight: Share of the appearance distance in the first
            pass cost (0: motion only, 1: appearance only within the gate).
        max_appearance_distance: Largest cosine distance that may match.
        feature_momentum: Weight of a track's old appearance when a new
            detection is blended in (0.9 keeps 90 %).
        reid_model: Optional ONNX re-id model; default: OpenCV descriptors.
        gate_m: Optional ground gate in metres (needs ``to_ground``).
        to_ground: Reference pixels -> ground metres.
        merge_fragments: Merge pieces of one tracked vehicle (see
            :class:`~dtdata.track.base.Tracker`).
    """

    name = "deepsort"

    def __init__(
        self,
        iou_threshold: float = 0.1,
        max_age: int = 10,
        min_hits: int = 3,
        appearance_weight: float = 0.5,
        max_appearance_distance: float = 0.3,
        feature_momentum: float = 0.9,
        reid_model: str | Path | None = None,
        gate_m: float | None = None,
        to_ground: GroundMap | None = None,
        merge_fragments: bool = True,
    ) -> None:
        super().__init__(iou_threshold, max_age, min_hits, gate_m=gate_m, to_ground=to_ground, merge_fragments=merge_fragments)
        self.appearance_weight = float(appearance_weight)
        self.max_appearance_distance = float(max_appearance_distance)
        self.feature_momentum = float(feature_momentum)
        self.describe = OnnxReid(reid_model) if reid_model else ColorTexture()
        self._features: np.ndarray | None = None

    def associate(self, dets: Detections, image: np.ndarray | None) -> tuple[list[tuple[int, int]], np.ndarray]:
        n, m = len(self.tracks), len(dets)
        self._features = self.describe(image, dets.boxes) if image is not None and m else None
        if not n or not m:
            return [], np.ones(m, bool)
        preds = self.kf.boxes()
        d2 = self.kf.mahalanobis(dets.boxes)
        feasible = (d2 <= CHI2_95_4DOF) & self.ground_feasible(preds, dets.boxes)
        cost = d2 / CHI2_95_4DOF
        confirmed = np.array([t.confirmed for t in self.tracks])
        feats = [t.feature for t in self.tracks]
        if self._features is not None and all(f is not None for f in feats):
            app = 1.0 - np.stack(feats) @ self._features.T  # type: ignore[arg-type]
            feasible &= app <= self.max_appearance_distance
            w = self.appearance_weight
            cost = w * app + (1 - w) * cost
        feasible &= confirmed[:, None]
        r, c = assign(cost, feasible)
        matches = [(int(i), int(j)) for i, j in zip(r, c, strict=True)]
        # IoU pass: tentative tracks, and confirmed ones seen in the previous frame only;
        # a track lost for longer must be found again by its appearance.
        recent = np.array([not t.confirmed or t.misses == 0 for t in self.tracks])
        t_left = np.setdiff1d(np.flatnonzero(recent), r)
        d_left = np.setdiff1d(np.arange(m), c)
        matches += self.iou_match(t_left, d_left, preds, dets.boxes, self.iou_threshold)
        return matches, np.ones(m, bool)

    def on_update(self, index: np.ndarray, dets: Detections, det_index: np.ndarray) -> None:
        if self._features is None:
            return
        a = self.feature_momentum
        for ti, di in zip(index, det_index, strict=True):
            t = self.tracks[ti]
            f = self._features[di]
            t.feature = f if t.feature is None else a * t.feature + (1 - a) * f
            t.feature = t.feature / max(float(np.linalg.norm(t.feature)), 1e-12)

    def on_new(self, first: int, dets: Detections, det_index: np.ndarray) -> None:
        if self._features is None:
            return
        for k, di in enumerate(det_index):
            self.tracks[first + k].feature = self._features[di]
