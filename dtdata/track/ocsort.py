"""OC-SORT: observation-centric SORT, which recovers tracks after occlusion.

Cao et al. (CVPR 2023). Three changes to SORT, all driven by the last real
observations instead of the Kalman prediction alone:

- **momentum** (OCM): the association cost adds, weighted by ``inertia``,
  how well the direction from a track's last observation to a detection
  agrees with the track's direction of travel measured over ``delta_t``
  frames, so two vehicles that pass close by are not swapped;
- **recovery** (OCR): tracks still unmatched are matched a second time
  using their last observed box rather than the prediction, which drifted
  while the vehicle was hidden;
- **re-update** (ORU): when a lost track is found again, its filter goes
  back to the last observation and is updated along a straight virtual path
  to the new one, removing the error it accumulated while coasting.

Example:
    >>> tracker = OcSortTracker(delta_t=3, inertia=0.2)
    >>> rows = tracker.update(detections)  # doctest: +SKIP
"""

from __future__ import annotations

import numpy as np

from dtdata.boxes import iou_matrix
from dtdata.track.base import GroundMap, Tracker, assign
from dtdata.track.kalman import KalmanBank, to_z
from dtdata.types import Detections

__all__ = ["OcSortTracker"]


class OcSortTracker(Tracker):
    """Observation-centric SORT.

    Args:
        iou_threshold: Smallest IoU for a match (both passes).
        max_age: Frames a confirmed track survives without a match.
        min_hits: Matched frames in a row before a track is confirmed.
        delta_t: Frames between the two observations that give a track's
            direction of travel.
        inertia: Weight of the direction agreement in the cost (0 = SORT).
        gate_m: Optional ground gate in metres (needs ``to_ground``).
        to_ground: Reference pixels -> ground metres.
        merge_fragments: Merge pieces of one tracked vehicle (see
            :class:`~dtdata.track.base.Tracker`).
    """

    name = "ocsort"

    def __init__(
        self,
        iou_threshold: float = 0.1,
        max_age: int = 10,
        min_hits: int = 3,
        delta_t: int = 3,
        inertia: float = 0.2,
        gate_m: float | None = None,
        to_ground: GroundMap | None = None,
        merge_fragments: bool = True,
    ) -> None:
        super().__init__(iou_threshold, max_age, min_hits, gate_m=gate_m, to_ground=to_ground, history=delta_t + 1, merge_fragments=merge_fragments)
        self.delta_t = int(delta_t)
        self.inertia = float(inertia)

    def _directions(self) -> tuple[np.ndarray, np.ndarray]:
        """Unit direction of travel per track (N, 2) and whether it is known."""
        n = len(self.tracks)
        d = np.zeros((n, 2))
        known = np.zeros(n, bool)
        for i, t in enumerate(self.tracks):
            if len(t.history) < 2:
                continue
            # The observation delta_t frames back, or the oldest one kept.
            target = t.history[-1][0] - self.delta_t
            old = next((b for f, b in t.history if f >= target), t.history[0][1])
            v = to_z(t.history[-1][1])[0, :2] - to_z(old)[0, :2]
            norm = np.hypot(*v)
            if norm > 1e-6:
                d[i], known[i] = v / norm, True
        return d, known

    def associate(self, dets: Detections, image: np.ndarray | None) -> tuple[list[tuple[int, int]], np.ndarray]:
        n, m = len(self.tracks), len(dets)
        if not n or not m:
            return [], np.ones(m, bool)
        preds = self.kf.boxes()
        iou = iou_matrix(preds, dets.boxes)
        direction, known = self._directions()
        last = np.array([to_z(t.last_box)[0, :2] for t in self.tracks])
        to_det = to_z(dets.boxes)[:, :2][None, :, :] - last[:, None, :]
        to_det /= np.maximum(np.linalg.norm(to_det, axis=2, keepdims=True), 1e-6)
        cos = np.clip((to_det * direction[:, None, :]).sum(-1), -1.0, 1.0)
        angle = (np.pi / 2 - np.abs(np.arccos(cos))) / np.pi  # in [-0.5, 0.5]
        angle_cost = np.where(known[:, None], angle, 0.0) * self.inertia * dets.scores[None, :]
        ground = self.ground_feasible(preds, dets.boxes)
        feasible = (iou >= self.iou_threshold) & (iou > 0) & ground
        r, c = assign(-(iou + angle_cost), feasible)
        matches = [(int(i), int(j)) for i, j in zip(r, c, strict=True)]
        # Recovery: the last observed box of each still unmatched track.
        t_left = np.setdiff1d(np.arange(n), r)
        d_left = np.setdiff1d(np.arange(m), c)
        if len(t_left) and len(d_left):
            last_boxes = np.array([self.tracks[i].last_box for i in t_left])
            iou2 = iou_matrix(last_boxes, dets.boxes[d_left])
            feas2 = (iou2 >= self.iou_threshold) & (iou2 > 0) & ground[np.ix_(t_left, d_left)]
            r2, c2 = assign(1.0 - iou2, feas2)
            matches += [(int(t_left[i]), int(d_left[j])) for i, j in zip(r2, c2, strict=True)]
        return matches, np.ones(m, bool)

    def correct(self, matches: list[tuple[int, int]], dets: Detections) -> None:
        # Re-update: a track found again after a gap follows a virtual straight path.
        for ti, di in matches:
            t = self.tracks[ti]
            gap = self.frame - t.last_frame
            if gap <= 1:
                continue
            one = KalmanBank()
            one.x, one.P = self.kf.saved_x[ti : ti + 1].copy(), self.kf.saved_P[ti : ti + 1].copy()
            one.saved_x, one.saved_P = one.x.copy(), one.P.copy()
            a, b = t.last_box, dets.boxes[di]
            for k in range(1, gap):
                one.predict()
                one.update(np.array([0]), (a + (b - a) * k / gap)[None])
            one.predict()
            self.kf.x[ti], self.kf.P[ti] = one.x[0], one.P[0]
        super().correct(matches, dets)
