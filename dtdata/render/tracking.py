"""CLEAR-MOT and identity metrics of a recording's boxes against synthetic truth.

The report shows how well vehicles were tracked where a recording has
ground truth. :func:`box_tracking_metrics` matches, frame by frame, the
tracks' boxes (``bbox*``, frame pixels) to the true boxes of the fully
visible vehicles of ``truth.parquet`` at an IoU of at least 0.5, feeds the
matches to py-motmetrics' ``MOTAccumulator`` and returns MOTA, MOTP, IDF1,
identity switches, precision and recall. Rows whose box touches the frame
border, and truth of vehicles only partly in view, are left out: the
build does not measure cut boxes.

Example:
    >>> box_tracking_metrics(tracks, truth, video_start_frame=0)["idf1"]  # doctest: +SKIP
    0.97
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

__all__ = ["box_tracking_metrics", "iou_matrix"]

_FULLY_VISIBLE = 0.99


def iou_matrix(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """IoU of every box in ``a`` (N, 4) with every box in ``b`` (M, 4), both ``x, y, w, h``."""
    a = np.asarray(a, float).reshape(-1, 4)
    b = np.asarray(b, float).reshape(-1, 4)
    ax2, ay2 = a[:, 0] + a[:, 2], a[:, 1] + a[:, 3]
    bx2, by2 = b[:, 0] + b[:, 2], b[:, 1] + b[:, 3]
    iw = np.clip(np.minimum(ax2[:, None], bx2[None]) - np.maximum(a[:, 0, None], b[None, :, 0]), 0, None)
    ih = np.clip(np.minimum(ay2[:, None], by2[None]) - np.maximum(a[:, 1, None], b[None, :, 1]), 0, None)
    inter = iw * ih
    union = (a[:, 2] * a[:, 3])[:, None] + (b[:, 2] * b[:, 3])[None] - inter
    return np.where(union > 0, inter / np.where(union > 0, union, 1), 0.0)


def box_tracking_metrics(
    tracks: pd.DataFrame, truth: pd.DataFrame, video_start_frame: int = 0, min_iou: float = 0.5
) -> dict[str, Any]:
    """MOTA, MOTP (1 - IoU), IDF1, switches, precision and recall of the tracks' boxes.

    Args:
        tracks: The tracks table (``frame``, ``trackId``, ``bbox*``, ``atBorder``).
        truth: ``truth.parquet`` of the synthetic flight.
        video_start_frame: Video frame of the recording's frame 0.
        min_iou: Smallest IoU that counts as a match.

    Returns:
        ``{"mota", "motp", "idf1", "idSwitches", "precision", "recall",
        "truthBoxes", "predictedBoxes"}``.
    """
    import motmetrics as mm

    box = ["bboxLeft", "bboxTop", "bboxWidth", "bboxHeight"]
    pred = tracks[tracks["bboxLeft"].notna()]
    if "atBorder" in pred:
        pred = pred[~pred["atBorder"].astype(bool)]
    pred = pred.assign(vframe=pred["frame"] + video_start_frame)
    lo = video_start_frame
    hi = lo + (int(tracks["frame"].max()) if len(tracks) else -1)
    gt = truth[(truth["frame"] >= lo) & (truth["frame"] <= hi) & (truth["visibility"] >= _FULLY_VISIBLE)]
    acc = mm.MOTAccumulator(auto_id=True)
    pred_by_frame = dict(tuple(pred.groupby("vframe")))
    gt_by_frame = dict(tuple(gt.groupby("frame")))
    for f in sorted(set(pred_by_frame) | set(gt_by_frame)):
        g = gt_by_frame.get(f, gt.iloc[:0])
        p = pred_by_frame.get(f, pred.iloc[:0])
        iou = iou_matrix(g[box].to_numpy(), p[box].to_numpy())
        dist = np.where(iou >= min_iou, 1.0 - iou, np.nan)
        acc.update(g["trackId"].to_numpy(), p["trackId"].to_numpy(), dist)
    names = ["mota", "motp", "idf1", "num_switches", "precision", "recall"]
    summary = mm.metrics.create().compute(acc, metrics=names, name="rec")
    row = summary.loc["rec"]
    return {
        "mota": float(row["mota"]),
        "motp": float(row["motp"]),
        "idf1": float(row["idf1"]),
        "idSwitches": int(row["num_switches"]),
        "precision": float(row["precision"]),
        "recall": float(row["recall"]),
        "truthBoxes": int(len(gt)),
        "predictedBoxes": int(len(pred)),
    }
