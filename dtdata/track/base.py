"""What every dtdata tracker shares: the track life cycle and the common interface.

A tracker is fed the detections of one frame at a time (reference pixels,
after stabilisation) and returns ``(frame, track id, box, score)`` rows for
the detections it assigns to confirmed tracks. Subclasses only decide how
detections are associated with the predicted tracks
(:meth:`Tracker.associate`); birth, confirmation, deletion, Kalman
prediction and the rows are handled here, the same way for every tracker:

- **birth**: an unmatched detection whose score is at least
  ``new_track_score`` starts a tentative track;
- **confirmation**: a tentative track that is matched ``min_hits`` frames in
  a row is confirmed; its earlier rows are then reported too;
- **deletion**: a tentative track dies at its first miss, a confirmed one
  after ``max_age`` frames without a match.

Ids start at 1 for every tracker instance, so a new instance per recording
gives fresh ids. With ``gate_m`` and a ``to_ground`` mapping (reference
pixels -> metres), a track and a detection whose box centres are more than
``gate_m`` apart on the ground cannot be matched, whatever their overlap.

Example:
    >>> from dtdata.track import make_tracker
    >>> tracker = make_tracker("bytetrack", {"max_age": 20})  # doctest: +SKIP
    >>> rows = tracker.update(detections)  # doctest: +SKIP
"""

from __future__ import annotations

import abc
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.optimize import linear_sum_assignment

from dtdata.boxes import iou_matrix
from dtdata.track.kalman import KalmanBank, to_z
from dtdata.types import Detections

__all__ = ["Tracker", "Track", "Row", "assign", "GroundMap"]

#: ``(frame, track id, box x1 y1 x2 y2 in reference pixels, score)``.
Row = tuple[int, int, np.ndarray, float]

#: Maps (N, 2) reference pixels to (N, 2) ground metres.
GroundMap = Callable[[np.ndarray], np.ndarray]

_INF = 1e6




def assign(cost: np.ndarray, feasible: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Minimum-cost matching of rows to columns among feasible pairs only.

    Returns the matched ``(rows, cols)``; infeasible pairs are never matched.
    """
    if cost.size == 0 or not feasible.any():
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    # Solve only on the rows and columns that have a feasible pair (cheap at 300 objects).
    rs = np.flatnonzero(feasible.any(1))
    cs = np.flatnonzero(feasible.any(0))
    sub = np.where(feasible[np.ix_(rs, cs)], cost[np.ix_(rs, cs)], _INF)
    r, c = linear_sum_assignment(sub)
    ok = sub[r, c] < _INF
    return rs[r[ok]], cs[c[ok]]


@dataclass
class Track:
    """Book-keeping of one track (its filter lives in the tracker's :class:`KalmanBank`)."""

    id: int
    hits: int = 1
    misses: int = 0
    confirmed: bool = False
    pending: list[Row] = field(default_factory=list)
    last_box: np.ndarray = field(default_factory=lambda: np.zeros(4))
    last_frame: int = 0
    history: list[tuple[int, np.ndarray]] = field(default_factory=list)  # recent (frame, box)
    feature: np.ndarray | None = None


class Tracker(abc.ABC):
    """Online tracker over per-frame detections (see the module docs).

    Args:
        iou_threshold: Smallest IoU between a predicted and a detected box
            for them to be matched.
        max_age: Frames a confirmed track survives without a match.
        min_hits: Matched frames in a row before a track is confirmed.
        new_track_score: Smallest detection score that may start a track.
        gate_m: Largest ground distance (m) between a track and a detection
            that may be matched; needs ``to_ground``. None: no ground gate.
        to_ground: Reference pixels -> ground metres, for ``gate_m``.
        history: Recent observations kept per track (used by OC-SORT).
        merge_fragments: Treat detections that lie inside one confirmed
            track's predicted box as pieces of that vehicle: two or more are
            merged into their union box, and none of them starts a track.
            Blob detectors split vehicles whose colour is close to the road
            (a grey roof leaves only the windows); in top-down views vehicles
            do not overlap, so a box inside a tracked vehicle is that vehicle.
            Detections that the detector cut apart from one blob
            (``Detections.blob``; the built-in detector in oblique views,
            where vehicles overlap in the picture) are not merged.
    """

    #: Registry name, set by subclasses.
    name = "base"

    def __init__(
        self,
        iou_threshold: float = 0.1,
        max_age: int = 10,
        min_hits: int = 3,
        new_track_score: float = 0.0,
        gate_m: float | None = None,
        to_ground: GroundMap | None = None,
        history: int = 1,
        merge_fragments: bool = True,
    ) -> None:
        self.iou_threshold = float(iou_threshold)
        self.max_age = int(max_age)
        self.min_hits = int(min_hits)
        self.new_track_score = float(new_track_score)
        self.gate_m = gate_m
        self.to_ground = to_ground
        self._history = max(1, int(history))
        self.merge_fragments = bool(merge_fragments)
        self.tracks: list[Track] = []
        self.kf = KalmanBank()
        self._next_id = 1
        self.frame = -1
        self.image: np.ndarray | None = None

    # -- what subclasses implement -------------------------------------------

    @abc.abstractmethod
    def associate(
        self, dets: Detections, image: np.ndarray | None
    ) -> tuple[list[tuple[int, int]], np.ndarray]:
        """Match the predicted tracks with this frame's detections.

        Called after every track was predicted to this frame
        (``self.kf.boxes()`` are the predictions, in the order of
        ``self.tracks``).

        Returns:
            ``(track index, detection index)`` pairs, and a boolean mask over
            detections of those that may start a track when unmatched.
        """

    def on_update(self, index: np.ndarray, dets: Detections, det_index: np.ndarray) -> None:
        """Hook after tracks ``index`` were corrected with detections ``det_index``.

        ``self.image`` holds the frame, when the caller passed one.
        """
        return None

    # -- shared machinery ------------------------------------------------------

    def ground_feasible(self, track_boxes: np.ndarray, det_boxes: np.ndarray) -> np.ndarray:
        """(N, M) mask of pairs within ``gate_m`` on the ground (all True without a gate)."""
        n, m = len(track_boxes), len(det_boxes)
        if self.gate_m is None or self.to_ground is None or not n or not m:
            return np.ones((n, m), bool)
        a = self.to_ground(to_z(track_boxes)[:, :2])
        b = self.to_ground(to_z(det_boxes)[:, :2])
        d = np.linalg.norm(a[:, None, :] - b[None, :, :], axis=2)
        return d <= self.gate_m

    def iou_match(
        self, track_idx: np.ndarray, det_idx: np.ndarray, track_boxes: np.ndarray, det_boxes: np.ndarray, threshold: float
    ) -> list[tuple[int, int]]:
        """Hungarian matching on IoU among the given tracks and detections."""
        if not len(track_idx) or not len(det_idx):
            return []
        iou = iou_matrix(track_boxes[track_idx], det_boxes[det_idx])
        feasible = (iou >= threshold) & (iou > 0) & self.ground_feasible(track_boxes[track_idx], det_boxes[det_idx])
        r, c = assign(1.0 - iou, feasible)
        return [(int(track_idx[i]), int(det_idx[j])) for i, j in zip(r, c, strict=True)]

    def correct(self, matches: list[tuple[int, int]], dets: Detections) -> None:
        """Kalman update of matched tracks; subclasses may override (OC-SORT re-update)."""
        if matches:
            ti = np.array([m[0] for m in matches])
            di = np.array([m[1] for m in matches])
            self.kf.update(ti, dets.boxes[di])

    def update(self, dets: Detections, image: np.ndarray | None = None) -> list[Row]:
        """Advance one frame.

        Args:
            dets: This frame's detections (reference pixels).
            image: The frame in reference pixels (BGR), for trackers that
                use appearance; others ignore it.

        Returns:
            ``(frame, track id, box, score)`` for every detection assigned to
            a confirmed track, including the detections a track collected
            before it was confirmed (reported when it is confirmed).
        """
        self.frame = dets.frame
        self.image = image
        self.kf.predict()
        inside = np.zeros(len(dets), bool)
        if self.merge_fragments and len(dets) and self.tracks:
            dets, inside = self._merge_fragments(dets)
        matches, may_start = self.associate(dets, image)
        may_start = may_start & ~inside
        self.correct(matches, dets)
        if matches:
            self.on_update(np.array([m[0] for m in matches]), dets, np.array([m[1] for m in matches]))
        out: list[Row] = []
        matched_t = set()
        matched_d = set()
        for ti, di in matches:
            matched_t.add(ti)
            matched_d.add(di)
            t = self.tracks[ti]
            box = dets.boxes[di].copy()
            row = (dets.frame, t.id, box, float(dets.scores[di]))
            t.misses = 0
            t.hits += 1
            t.last_box, t.last_frame = box, dets.frame
            t.history.append((dets.frame, box))
            del t.history[: -self._history]
            if t.confirmed:
                out.append(row)
            else:
                t.pending.append(row)
                if t.hits >= self.min_hits:
                    t.confirmed = True
                    out.extend(t.pending)
                    t.pending = []
        keep = np.ones(len(self.tracks), bool)
        for i, t in enumerate(self.tracks):
            if i in matched_t:
                continue
            t.misses += 1
            if not t.confirmed or t.misses > self.max_age:
                keep[i] = False
        self.tracks = [t for t, k in zip(self.tracks, keep, strict=True) if k]
        self.kf.keep(keep)
        new = [
            d
            for d in range(len(dets))
            if d not in matched_d and may_start[d] and dets.scores[d] >= self.new_track_score
        ]
        if new:
            self.kf.add(dets.boxes[new])
            for d in new:
                box = dets.boxes[d].copy()
                t = Track(id=self._next_id, last_box=box, last_frame=dets.frame, history=[(dets.frame, box)])
                self._next_id += 1
                row = (dets.frame, t.id, box, float(dets.scores[d]))
                if self.min_hits <= 1:
                    t.confirmed = True
                    out.append(row)
                else:
                    t.pending.append(row)
                self.tracks.append(t)
            self.on_new(len(self.tracks) - len(new), dets, np.array(new))
        return out

    def _merge_fragments(self, dets: Detections) -> tuple[Detections, np.ndarray]:
        """Merge detections inside one confirmed track's predicted box; mark those inside one."""
        conf = np.flatnonzero([t.confirmed for t in self.tracks])
        if not len(conf):
            return dets, np.zeros(len(dets), bool)
        pred = self.kf.boxes()[conf]
        b = dets.boxes
        ix = np.maximum(0.0, np.minimum(b[:, None, 2], pred[None, :, 2]) - np.maximum(b[:, None, 0], pred[None, :, 0]))
        iy = np.maximum(0.0, np.minimum(b[:, None, 3], pred[None, :, 3]) - np.maximum(b[:, None, 1], pred[None, :, 1]))
        area = np.maximum((b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1]), 1e-9)
        share = ix * iy / area[:, None]  # (dets, tracks): share of each detection inside each prediction
        within = share >= 0.6
        single = within.sum(1) == 1
        owner = np.where(single, within.argmax(1), -1)
        keep = np.ones(len(b), bool)
        boxes, scores = b.copy(), dets.scores.copy()
        pred_area = (pred[:, 2] - pred[:, 0]) * (pred[:, 3] - pred[:, 1])
        for t in np.unique(owner[owner >= 0]):
            group = np.flatnonzero(owner == t)
            if len(group) < 2:
                continue
            if dets.blob is not None:
                ids = dets.blob[group]
                cut = ids[ids >= 0]
                if len(np.unique(cut)) < len(cut):
                    continue  # the detector cut these apart: vehicles that overlap in the picture
            u = np.concatenate([b[group, :2].min(0), b[group, 2:].max(0)])
            if (u[2] - u[0]) * (u[3] - u[1]) > 1.5 * pred_area[t]:
                continue  # the pieces span more than one vehicle
            boxes[group[0]], scores[group[0]] = u, scores[group].max()
            keep[group[1:]] = False
        merged = Detections(dets.frame, boxes[keep], scores[keep], space=dets.space)
        return merged, (owner >= 0)[keep]

    def on_new(self, first: int, dets: Detections, det_index: np.ndarray) -> None:
        """Hook after tracks ``first:`` were born from detections ``det_index``."""
        return None

    @classmethod
    def from_params(cls, params: dict[str, Any], to_ground: GroundMap | None = None) -> Tracker:
        """Build from recipe parameters, taking the ones this tracker knows."""
        import inspect

        names = set(inspect.signature(cls.__init__).parameters) - {"self", "to_ground"}
        return cls(**{k: v for k, v in params.items() if k in names}, to_ground=to_ground)
