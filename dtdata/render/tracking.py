"""CLEAR-MOT and identity metrics of a recording's boxes against synthetic truth, for the report.

The report shows how well vehicles were tracked where a recording has
ground truth. :func:`box_tracking_metrics` scores the tracks' boxes
(``bbox*``, frame pixels) against the true boxes of ``truth.parquet`` with
the same scorer as ``dtdata evaluate tracks``
(:func:`dtdata.track.evaluation.evaluate_tracks`, image space, IoU at least
0.5). Rows whose box touches the frame border are left out (the build does
not measure cut boxes), and true vehicles less than fully visible are
ignored: a box on them is neither a match nor a false positive.

Example:
    >>> box_tracking_metrics(tracks, truth, video_start_frame=0)["idf1"]  # doctest: +SKIP
    0.97
"""

from __future__ import annotations

from typing import Any

import pandas as pd

__all__ = ["box_tracking_metrics"]

# Truth of vehicles less visible than this (share of the box in view) is ignored.
_FULLY_VISIBLE = 0.99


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
        "truthBoxes", "predictedBoxes"}``; ``truthBoxes`` counts the fully
        visible true boxes of the recording's frames.
    """
    from dtdata.track.evaluation import evaluate_tracks
    from dtdata.track.readers import rows_from_table

    pred = tracks[tracks["bboxLeft"].notna()]
    if "atBorder" in pred:
        pred = pred[~pred["atBorder"].astype(bool)]
    pred = pred.assign(frame=pred["frame"] + video_start_frame)
    lo = video_start_frame
    hi = lo + (int(tracks["frame"].max()) if len(tracks) else -1)
    gt = truth[(truth["frame"] >= lo) & (truth["frame"] <= hi)]
    m = evaluate_tracks(
        rows_from_table(gt, "truth"), rows_from_table(pred, "tracks"), "image", min_iou, _FULLY_VISIBLE
    )
    return {
        "mota": float(m["mota"]),
        "motp": float(m["motp"]),
        "idf1": float(m["idf1"]),
        "idSwitches": int(m["num_switches"]),
        "precision": float(m["precision"]),
        "recall": float(m["recall"]),
        "truthBoxes": int((gt["visibility"] >= _FULLY_VISIBLE).sum()) if "visibility" in gt else int(len(gt)),
        "predictedBoxes": int(len(pred)),
    }
