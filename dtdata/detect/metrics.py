"""Detection metrics: matching at an IoU threshold, precision, recall and AP.

Pure functions over arrays. Matching is one-to-one per frame and class,
maximising total IoU (Hungarian assignment) among pairs at or above the
threshold. Ground-truth boxes marked ``ignore`` (partly outside the image,
say) are neither missed when undetected nor make a detection that lies mostly
(half its area or more) on them a false positive.

AP follows the COCO rule: detections of all frames sorted by score, the
precision envelope sampled at 101 recall points; AP@0.5:0.95 is the mean
over the IoU thresholds 0.50, 0.55, ..., 0.95.

Example:
    >>> import numpy as np
    >>> gt = np.array([[0, 0, 10, 10.0]])
    >>> pred = np.array([[1, 1, 10, 10.0], [50, 50, 60, 60.0]])
    >>> pi, gi = match_boxes(pred, gt, 0.5)
    >>> pi.tolist(), gi.tolist()
    ([0], [0])
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.optimize import linear_sum_assignment

from dtdata.boxes import iou_matrix

__all__ = ["iou_matrix", "match_boxes", "FrameBoxes", "evaluate_detections", "ClassMetrics", "frames_from_rows"]

IOU_THRESHOLDS = tuple(np.round(np.arange(0.5, 0.951, 0.05), 2))




def match_boxes(pred: np.ndarray, gt: np.ndarray, iou_threshold: float) -> tuple[np.ndarray, np.ndarray]:
    """One-to-one matches (pred indices, gt indices) with IoU >= ``iou_threshold``."""
    if len(pred) == 0 or len(gt) == 0:
        return np.zeros(0, int), np.zeros(0, int)
    iou = iou_matrix(pred, gt)
    cost = np.where(iou >= iou_threshold, 1.0 - iou, 2.0)
    r, c = linear_sum_assignment(cost)
    ok = iou[r, c] >= iou_threshold
    return r[ok], c[ok]


@dataclass(frozen=True)
class FrameBoxes:
    """Predictions and ground truth of one frame.

    Attributes:
        pred: (N, 4) predicted boxes; ``pred_scores`` (N,), ``pred_labels`` (N,) class names.
        gt: (M, 4) true boxes; ``gt_labels`` (M,); ``gt_ignore`` (M,) bool.
    """

    pred: np.ndarray
    pred_scores: np.ndarray
    pred_labels: np.ndarray
    gt: np.ndarray
    gt_labels: np.ndarray
    gt_ignore: np.ndarray


@dataclass(frozen=True)
class ClassMetrics:
    """Metrics of one class (or ``all``) at the operating point and as AP."""

    name: str
    num_gt: int
    num_pred: int
    tp: int
    fp: int
    fn: int
    precision: float
    recall: float
    ap50: float
    ap50_95: float

    def to_dict(self) -> dict[str, float | int | str]:
        """Plain-data form (for JSON)."""
        return dict(self.__dict__)


def _frame_outcome(fb: FrameBoxes, keep_p: np.ndarray, keep_g: np.ndarray, thr: float) -> tuple[np.ndarray, int]:
    """Per kept prediction: 1 true positive, 0 false positive, -1 on an ignored box; and #gt."""
    p = fb.pred[keep_p]
    g = fb.gt[keep_g]
    ign = fb.gt_ignore[keep_g]
    out = np.zeros(len(p), int)
    # Match against counted boxes first, then let ignored boxes absorb the rest.
    counted = np.flatnonzero(~ign)
    pi, gi = match_boxes(p, g[counted], thr)
    out[pi] = 1
    rest = np.flatnonzero(out == 0)
    if len(rest) and ign.any():
        # A prediction lying mostly on an ignored box is not a false positive.
        gi_ = g[ign]
        area = np.maximum((p[rest, 2] - p[rest, 0]) * (p[rest, 3] - p[rest, 1]), 1e-12)
        x1 = np.maximum(p[rest, None, 0], gi_[None, :, 0])
        y1 = np.maximum(p[rest, None, 1], gi_[None, :, 1])
        x2 = np.minimum(p[rest, None, 2], gi_[None, :, 2])
        y2 = np.minimum(p[rest, None, 3], gi_[None, :, 3])
        ioa = (np.clip(x2 - x1, 0, None) * np.clip(y2 - y1, 0, None)).max(axis=1) / area
        out[rest[ioa >= 0.5]] = -1
    return out, int((~ign).sum())


def _ap(scores: np.ndarray, tp: np.ndarray, num_gt: int) -> float:
    if num_gt == 0:
        return float("nan")
    if len(scores) == 0:
        return 0.0
    order = np.argsort(-scores, kind="stable")
    t = tp[order].astype(np.float64)
    ctp, cfp = np.cumsum(t), np.cumsum(1.0 - t)
    recall = ctp / num_gt
    precision = ctp / np.maximum(ctp + cfp, 1e-12)
    envelope = np.maximum.accumulate(precision[::-1])[::-1]
    points = np.linspace(0.0, 1.0, 101)
    idx = np.searchsorted(recall, points, side="left")
    sampled = np.where(idx < len(envelope), envelope[np.minimum(idx, len(envelope) - 1)], 0.0)
    return float(sampled.mean())


def evaluate_detections(
    frames: Iterable[FrameBoxes], iou_threshold: float = 0.5, class_aware: bool = True
) -> dict[str, ClassMetrics]:
    """Precision, recall (at ``iou_threshold``), AP@0.5 and AP@0.5:0.95 per class and over all.

    Args:
        frames: Predictions and ground truth frame by frame.
        iou_threshold: IoU for the precision/recall operating point.
        class_aware: Match only boxes of the same class (the ``all`` row
            always matches regardless of class).

    Returns:
        ``{class name: ClassMetrics}`` for every class in the ground truth
        or the predictions, plus ``"all"``.
    """
    frames = list(frames)
    names = sorted({str(x) for f in frames for x in (*f.gt_labels, *f.pred_labels)})
    groups: list[tuple[str, str | None]] = [("all", None)]
    if class_aware:
        groups += [(n, n) for n in names]
    out: dict[str, ClassMetrics] = {}
    for name, cls in groups:
        per_thr: dict[float, tuple[list[np.ndarray], list[np.ndarray], int]] = {}
        for thr in sorted({float(iou_threshold), *IOU_THRESHOLDS}):
            scores, tps, num_gt = [], [], 0
            for fb in frames:
                kp = np.ones(len(fb.pred), bool) if cls is None else fb.pred_labels.astype(str) == cls
                kg = np.ones(len(fb.gt), bool) if cls is None else fb.gt_labels.astype(str) == cls
                res, n = _frame_outcome(fb, kp, kg, thr)
                num_gt += n
                counted = res >= 0
                scores.append(fb.pred_scores[kp][counted])
                tps.append(res[counted])
            per_thr[thr] = (scores, tps, num_gt)
        s, t, num_gt = per_thr[float(iou_threshold)]
        tp = np.concatenate(t) if t else np.zeros(0)
        ntp = int(tp.sum())
        nfp = int(len(tp) - ntp)
        aps = []
        for thr in IOU_THRESHOLDS:
            s2, t2, g2 = per_thr[float(thr)]
            aps.append(_ap(np.concatenate(s2), np.concatenate(t2), g2))
        out[name] = ClassMetrics(
            name=name,
            num_gt=num_gt,
            num_pred=len(tp),
            tp=ntp,
            fp=nfp,
            fn=num_gt - ntp,
            precision=ntp / len(tp) if len(tp) else float("nan"),
            recall=ntp / num_gt if num_gt else float("nan"),
            ap50=aps[0],
            ap50_95=float(np.mean(aps)) if not np.isnan(aps).all() else float("nan"),
        )
    return out


def frames_from_rows(pred: Any, gt: Any) -> list[FrameBoxes]:
    """Pair two :class:`~dtdata.formats.detections.BoxRows` frame by frame (every frame in either)."""
    pi, gi = pred.by_frame(), gt.by_frame()
    out = []
    empty = np.zeros(0, int)
    for f in sorted(set(pi) | set(gi)):
        p, g = pi.get(f, empty), gi.get(f, empty)
        out.append(
            FrameBoxes(
                pred=pred.boxes[p],
                pred_scores=pred.scores[p],
                pred_labels=pred.labels[p],
                gt=gt.boxes[g],
                gt_labels=gt.labels[g],
                gt_ignore=np.zeros(len(g), bool),
            )
        )
    return out
