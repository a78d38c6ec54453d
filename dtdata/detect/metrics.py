"""Detection metrics: matching at an IoU threshold, precision, recall and AP.

Pure functions over arrays. Matching is one-to-one per frame and class,
maximising total IoU (Hungarian assignment) among pairs at or above the
threshold. The IoU is that of the axis-aligned boxes
(:func:`dtdata.boxes.iou_matrix`) or, with ``iou_kind="oriented"``, of the
oriented boxes as polygons (:func:`dtdata.boxes.oriented_iou_matrix`). Ground-truth boxes marked ``ignore`` (partly outside the image,
say) are neither missed when undetected nor make a detection that lies mostly
(half its area or more) on them a false positive.

AP follows the COCO rule: detections of all frames sorted by score, the
precision envelope sampled at 101 recall points; AP@0.5:0.95 is the mean
over the IoU thresholds 0.50, 0.55, ..., 0.95.

:func:`confusion_table` and :func:`heading_errors` match regardless of
class: which class each true box was given, and how far apart the long
axes of matched oriented boxes lie.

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

from dtdata.boxes import iou_matrix, oriented_intersection_matrix, oriented_iou_matrix

__all__ = [
    "iou_matrix",
    "match_boxes",
    "FrameBoxes",
    "evaluate_detections",
    "ClassMetrics",
    "frames_from_rows",
    "IOU_KINDS",
    "ConfusionTable",
    "confusion_table",
    "heading_errors",
    "heading_summary",
]

IOU_THRESHOLDS = tuple(np.round(np.arange(0.5, 0.951, 0.05), 2))
#: The IoUs :func:`evaluate_detections` can match with.
IOU_KINDS = ("axis", "oriented")
#: Heading agreement: the share of matched pairs within this many degrees.
HEADING_WITHIN_DEG = 10.0


def _match_iou(iou: np.ndarray, iou_threshold: float) -> tuple[np.ndarray, np.ndarray]:
    """One-to-one matches (row indices, column indices) of an IoU matrix, IoU >= ``iou_threshold``."""
    if iou.size == 0:
        return np.zeros(0, int), np.zeros(0, int)
    cost = np.where(iou >= iou_threshold, 1.0 - iou, 2.0)
    r, c = linear_sum_assignment(cost)
    ok = iou[r, c] >= iou_threshold
    return r[ok], c[ok]


def match_boxes(pred: np.ndarray, gt: np.ndarray, iou_threshold: float) -> tuple[np.ndarray, np.ndarray]:
    """One-to-one matches (pred indices, gt indices) with IoU >= ``iou_threshold``."""
    if len(pred) == 0 or len(gt) == 0:
        return np.zeros(0, int), np.zeros(0, int)
    return _match_iou(iou_matrix(pred, gt), iou_threshold)


@dataclass(frozen=True)
class FrameBoxes:
    """Predictions and ground truth of one frame.

    Attributes:
        pred: (N, 4) predicted boxes; ``pred_scores`` (N,), ``pred_labels`` (N,) class names.
        gt: (M, 4) true boxes; ``gt_labels`` (M,); ``gt_ignore`` (M,) bool.
        pred_oriented, gt_oriented: Optional (N, 5) and (M, 5) oriented boxes
            ``cx, cy, length, width, angle`` (needed by ``iou_kind="oriented"``
            and :func:`heading_errors`).
    """

    pred: np.ndarray
    pred_scores: np.ndarray
    pred_labels: np.ndarray
    gt: np.ndarray
    gt_labels: np.ndarray
    gt_ignore: np.ndarray
    pred_oriented: np.ndarray | None = None
    gt_oriented: np.ndarray | None = None

    def __post_init__(self) -> None:
        # Plain arrays (a pandas Series would index by label, not position).
        for name in ("pred", "gt"):
            object.__setattr__(self, name, np.asarray(getattr(self, name), np.float64).reshape(-1, 4))
        for name in ("pred_scores", "pred_labels", "gt_labels"):
            object.__setattr__(self, name, np.asarray(getattr(self, name)))
        object.__setattr__(self, "gt_ignore", np.asarray(self.gt_ignore, bool))
        for name in ("pred_oriented", "gt_oriented"):
            if getattr(self, name) is not None:
                object.__setattr__(self, name, np.asarray(getattr(self, name), np.float64).reshape(-1, 5))

    def iou(self, kind: str = "axis") -> np.ndarray:
        """The (N, M) IoU of every prediction with every true box, ``axis`` or ``oriented``.

        Raises:
            ValueError: An unknown kind, or ``oriented`` when a side has no oriented boxes.
        """
        if kind == "axis":
            return iou_matrix(self.pred, self.gt)
        if kind != "oriented":
            raise ValueError(f"iou_kind: expected one of {', '.join(IOU_KINDS)}, got {kind!r}")
        for side, o, n in (("predictions", self.pred_oriented, len(self.pred)), ("truth", self.gt_oriented, len(self.gt))):
            if o is None and n:
                raise ValueError(f"iou_kind 'oriented': the {side} have no oriented boxes")
        return oriented_iou_matrix(
            np.zeros((0, 5)) if self.pred_oriented is None else self.pred_oriented,
            np.zeros((0, 5)) if self.gt_oriented is None else self.gt_oriented,
        )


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


def _on_ignored(fb: FrameBoxes, p_idx: np.ndarray, g_idx: np.ndarray, kind: str) -> np.ndarray:
    """Per prediction ``p_idx``: the largest share of its area on one of the (ignored) true boxes ``g_idx``."""
    if kind == "oriented":
        po, go = fb.pred_oriented[p_idx], fb.gt_oriented[g_idx]
        area = np.maximum(po[:, 2] * po[:, 3], 1e-12)
        return oriented_intersection_matrix(po, go).max(axis=1) / area
    p, gi_ = fb.pred[p_idx], fb.gt[g_idx]
    area = np.maximum((p[:, 2] - p[:, 0]) * (p[:, 3] - p[:, 1]), 1e-12)
    x1 = np.maximum(p[:, None, 0], gi_[None, :, 0])
    y1 = np.maximum(p[:, None, 1], gi_[None, :, 1])
    x2 = np.minimum(p[:, None, 2], gi_[None, :, 2])
    y2 = np.minimum(p[:, None, 3], gi_[None, :, 3])
    return (np.clip(x2 - x1, 0, None) * np.clip(y2 - y1, 0, None)).max(axis=1) / area


def _frame_matches(
    fb: FrameBoxes, iou: np.ndarray, keep_p: np.ndarray, keep_g: np.ndarray, thr: float, kind: str
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Matches among the kept boxes (frame indices of preds and of counted true boxes), and per kept
    prediction its outcome: 1 true positive, 0 false positive, -1 on an ignored box."""
    p_idx, g_idx = np.flatnonzero(keep_p), np.flatnonzero(keep_g)
    ign = fb.gt_ignore[g_idx]
    out = np.zeros(len(p_idx), int)
    # Match against counted boxes first, then let ignored boxes absorb the rest.
    counted = g_idx[~ign]
    pi, gi = _match_iou(iou[np.ix_(p_idx, counted)], thr)
    out[pi] = 1
    rest = np.flatnonzero(out == 0)
    if len(rest) and ign.any():
        # A prediction lying mostly on an ignored box is not a false positive.
        out[rest[_on_ignored(fb, p_idx[rest], g_idx[ign], kind) >= 0.5]] = -1
    return p_idx[pi], counted[gi], out


def _frame_outcome(
    fb: FrameBoxes, keep_p: np.ndarray, keep_g: np.ndarray, thr: float, iou: np.ndarray | None = None, kind: str = "axis"
) -> tuple[np.ndarray, int]:
    """Per kept prediction: 1 true positive, 0 false positive, -1 on an ignored box; and #gt."""
    iou = fb.iou(kind) if iou is None else iou
    _, _, out = _frame_matches(fb, iou, keep_p, keep_g, thr, kind)
    return out, int((~fb.gt_ignore[keep_g]).sum())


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
    frames: Iterable[FrameBoxes], iou_threshold: float = 0.5, class_aware: bool = True, iou_kind: str = "axis"
) -> dict[str, ClassMetrics]:
    """Precision, recall (at ``iou_threshold``), AP@0.5 and AP@0.5:0.95 per class and over all.

    Args:
        frames: Predictions and ground truth frame by frame.
        iou_threshold: IoU for the precision/recall operating point.
        class_aware: Match only boxes of the same class (the ``all`` row
            always matches regardless of class).
        iou_kind: ``axis`` (IoU of the axis-aligned boxes) or ``oriented``
            (of the oriented boxes, which every frame with boxes must have).

    Returns:
        ``{class name: ClassMetrics}`` for every class in the ground truth
        or the predictions, plus ``"all"``.

    Raises:
        ValueError: An unknown ``iou_kind``, or ``oriented`` without oriented boxes.

    Example:
        >>> sq = np.array([[0, 0, 10, 10.0]])
        >>> fb = FrameBoxes(sq, np.ones(1), np.array(["car"]), sq, np.array(["car"]), np.zeros(1, bool),
        ...                 pred_oriented=np.array([[5, 5, 10, 10, 0.0]]), gt_oriented=np.array([[5, 5, 10, 10, 45.0]]))
        >>> evaluate_detections([fb], 0.5, iou_kind="axis")["all"].tp, evaluate_detections([fb], 0.8, iou_kind="oriented")["all"].tp
        (1, 0)
    """
    frames = list(frames)
    ious = [fb.iou(iou_kind) for fb in frames]
    names = sorted({str(x) for f in frames for x in (*f.gt_labels, *f.pred_labels)})
    groups: list[tuple[str, str | None]] = [("all", None)]
    if class_aware:
        groups += [(n, n) for n in names]
    out: dict[str, ClassMetrics] = {}
    for name, cls in groups:
        per_thr: dict[float, tuple[list[np.ndarray], list[np.ndarray], int]] = {}
        for thr in sorted({float(iou_threshold), *IOU_THRESHOLDS}):
            scores, tps, num_gt = [], [], 0
            for fb, iou in zip(frames, ious, strict=True):
                kp = np.ones(len(fb.pred), bool) if cls is None else fb.pred_labels.astype(str) == cls
                kg = np.ones(len(fb.gt), bool) if cls is None else fb.gt_labels.astype(str) == cls
                res, n = _frame_outcome(fb, kp, kg, thr, iou, iou_kind)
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
    """Pair two :class:`~dtdata.formats.detections.BoxRows` frame by frame (every frame in either).

    Their oriented boxes come along where they have them, and the truth's
    ``ignore`` marks (DOTA's difficult boxes) become ``gt_ignore``.
    """
    pi, gi = pred.by_frame(), gt.by_frame()
    out = []
    empty = np.zeros(0, int)
    p_or, g_or = getattr(pred, "oriented", None), getattr(gt, "oriented", None)
    g_ign = getattr(gt, "ignore", None)
    for f in sorted(set(pi) | set(gi)):
        p, g = pi.get(f, empty), gi.get(f, empty)
        out.append(
            FrameBoxes(
                pred=pred.boxes[p],
                pred_scores=pred.scores[p],
                pred_labels=pred.labels[p],
                gt=gt.boxes[g],
                gt_labels=gt.labels[g],
                gt_ignore=np.zeros(len(g), bool) if g_ign is None else g_ign[g],
                pred_oriented=None if p_or is None else p_or[p],
                gt_oriented=None if g_or is None else g_or[g],
            )
        )
    return out


def _agnostic_matches(
    frames: list[FrameBoxes], iou_threshold: float, iou_kind: str
) -> list[tuple[FrameBoxes, np.ndarray, np.ndarray, np.ndarray]]:
    """Per frame, class-agnostic matches (pred, gt indices) and each prediction's outcome."""
    out = []
    for fb in frames:
        kp, kg = np.ones(len(fb.pred), bool), np.ones(len(fb.gt), bool)
        pi, gi, res = _frame_matches(fb, fb.iou(iou_kind), kp, kg, iou_threshold, iou_kind)
        out.append((fb, pi, gi, res))
    return out


@dataclass(frozen=True)
class ConfusionTable:
    """Classes of class-agnostic matches.

    Attributes:
        counts: ``{truth class: {predicted class: matched pairs}}``.
        missed: ``{truth class: true boxes no prediction matched}``.
        false: ``{predicted class: predictions that matched no true box}``.
    """

    counts: dict[str, dict[str, int]]
    missed: dict[str, int]
    false: dict[str, int]

    def classes(self) -> list[str]:
        """Every class on either side, sorted."""
        names = set(self.counts) | set(self.missed) | set(self.false)
        names |= {p for row in self.counts.values() for p in row}
        return sorted(names)

    def to_dict(self) -> dict[str, dict]:
        """Plain-data form (for JSON): ``{"counts": ..., "missed": ..., "false": ...}``."""
        return {"counts": self.counts, "missed": self.missed, "false": self.false}


def confusion_table(frames: Iterable[FrameBoxes], iou_threshold: float = 0.5, iou_kind: str = "axis") -> ConfusionTable:
    """Which class each true box was given: one-to-one matches regardless of class.

    Ignored true boxes, and predictions lying mostly on them, are left out.

    Example:
        >>> sq = np.array([[0, 0, 10, 10.0]])
        >>> fb = FrameBoxes(sq, np.ones(1), np.array(["van"]), sq, np.array(["car"]), np.zeros(1, bool))
        >>> confusion_table([fb]).counts
        {'car': {'van': 1}}
    """
    counts: dict[str, dict[str, int]] = {}
    missed: dict[str, int] = {}
    false: dict[str, int] = {}
    for fb, pi, gi, res in _agnostic_matches(list(frames), iou_threshold, iou_kind):
        for p, g in zip(pi, gi, strict=True):
            row = counts.setdefault(str(fb.gt_labels[g]), {})
            row[str(fb.pred_labels[p])] = row.get(str(fb.pred_labels[p]), 0) + 1
        found = np.zeros(len(fb.gt), bool)
        found[gi] = True
        for g in np.flatnonzero(~found & ~fb.gt_ignore):
            missed[str(fb.gt_labels[g])] = missed.get(str(fb.gt_labels[g]), 0) + 1
        for p in np.flatnonzero(res == 0):
            false[str(fb.pred_labels[p])] = false.get(str(fb.pred_labels[p]), 0) + 1
    counts = {k: dict(sorted(v.items())) for k, v in sorted(counts.items())}
    return ConfusionTable(counts, dict(sorted(missed.items())), dict(sorted(false.items())))


def heading_errors(frames: Iterable[FrameBoxes], iou_threshold: float = 0.5, iou_kind: str = "oriented") -> np.ndarray:
    """Angle between the long axes of matched oriented boxes, degrees in [0, 90].

    Matches are one-to-one regardless of class (by ``iou_kind`` IoU), over the
    frames whose predictions and truth both have oriented boxes. A box's
    axis has no front, so 0 and 180 degrees agree.

    Example:
        >>> sq = np.array([[0, 0, 20, 10.0]])
        >>> fb = FrameBoxes(sq, np.ones(1), np.array(["car"]), sq, np.array(["car"]), np.zeros(1, bool),
        ...                 pred_oriented=np.array([[10, 5, 20, 10, 85.0]]), gt_oriented=np.array([[10, 5, 20, 10, -88.0]]))
        >>> heading_errors([fb], 0.1).tolist()
        [7.0]
    """
    usable = [fb for fb in frames if fb.pred_oriented is not None and fb.gt_oriented is not None]
    errors = []
    for fb, pi, gi, _ in _agnostic_matches(usable, iou_threshold, iou_kind):
        d = np.abs(fb.pred_oriented[pi, 4] - fb.gt_oriented[gi, 4]) % 180.0
        errors.append(np.minimum(d, 180.0 - d))
    return np.concatenate(errors) if errors else np.zeros(0)


def heading_summary(errors: np.ndarray, within_deg: float = HEADING_WITHIN_DEG) -> dict[str, float | int]:
    """Matched pairs, the share within ``within_deg``, and the median and 90th percentile error.

    Example:
        >>> heading_summary(np.array([1.0, 2.0, 30.0, 4.0]))["share_within"]
        0.75
    """
    e = np.asarray(errors, np.float64)
    n = len(e)
    return {
        "matched": n,
        "within_deg": float(within_deg),
        "share_within": float((e <= within_deg).mean()) if n else float("nan"),
        "median_deg": float(np.median(e)) if n else float("nan"),
        "p90_deg": float(np.percentile(e, 90)) if n else float("nan"),
    }
