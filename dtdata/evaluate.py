"""Accuracy of a build against exact ground truth.

:func:`evaluate_kinematics` matches the rows of a recording to the true
vehicles of a synthetic flight frame by frame (Hungarian assignment on
ground distance, gated at ``max_distance_m``) and reports how many true
vehicles were found and how far positions, speeds and headings are off.

Example:
    >>> m = evaluate_kinematics("build/demo/demo01")  # doctest: +SKIP
    >>> m["speedErrorMedianKmh"]  # doctest: +SKIP
    0.41
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
from scipy.optimize import linear_sum_assignment

from dtdata.errors import InputError, UsageError
from dtdata.io import load

__all__ = ["MIN_TRACK_SECONDS", "TRUTH_COLUMNS", "evaluate_kinematics", "match_rows", "truth_preceding"]

#: Error statistics of ``dtdata evaluate kinematics`` and ``dtdata report`` are
#: over tracks at least this long (s); shorter ones are mostly fragments.
MIN_TRACK_SECONDS = 2.0

#: Columns a ground-truth table must hold (``truth.parquet`` of ``dtdata synth``).
TRUTH_COLUMNS = ("frame", "trackId", "xCenter", "yCenter", "visibility", "speed",
                 "xAcceleration", "yAcceleration", "heading")  # fmt: skip

# A true vehicle counts when it is fully in view for at least this many
# frames, and counts as found when it is matched on at least half of them.
_MIN_VISIBLE_FRAMES = 15
_FULLY_VISIBLE = 0.99


def match_rows(pred: pd.DataFrame, truth: pd.DataFrame, max_distance_m: float) -> pd.DataFrame:
    """Match predicted rows to truth rows per frame by ground distance.

    Both frames need ``frame``, ``xCenter``, ``yCenter`` (same frame
    numbering). Returns one row per match with the index of each side
    (``pred_index``, ``truth_index``) and the distance in metres.
    """
    out: list[tuple[int, int, float]] = []
    pred_groups = dict(tuple(pred.groupby("frame")))
    for frame, t in truth.groupby("frame"):
        p = pred_groups.get(frame)
        if p is None or len(p) == 0:
            continue
        tp = t[["xCenter", "yCenter"]].to_numpy()
        pp = p[["xCenter", "yCenter"]].to_numpy()
        d = np.linalg.norm(tp[:, None, :] - pp[None, :, :], axis=2)
        cost = np.where(d <= max_distance_m, d, 1e6)
        r, c = linear_sum_assignment(cost)
        for i, j in zip(r, c, strict=True):
            if d[i, j] <= max_distance_m:
                out.append((int(p.index[j]), int(t.index[i]), float(d[i, j])))
    return pd.DataFrame(out, columns=["pred_index", "truth_index", "distance"])


def _angle_diff(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.abs((a - b + 180.0) % 360.0 - 180.0)


def truth_preceding(truth: pd.DataFrame) -> pd.Series:
    """trackId of each truth row's preceding vehicle (same lane, nearest ahead), -1 when none.

    Needs ``frame``, ``trackId``, ``laneIndex``, ``xCenter`` and
    ``xVelocity`` (the synthetic road runs along x).
    """
    out = pd.Series(-1, index=truth.index, dtype=np.int64)
    for _, g in truth.groupby(["frame", "laneIndex"]):
        if len(g) < 2:
            continue
        x = g["xCenter"].to_numpy()
        sign = np.sign(np.median(g["xVelocity"].to_numpy())) or 1.0
        ds = (x[None, :] - x[:, None]) * sign
        ds = np.where(ds > 0, ds, np.inf)
        j = np.argmin(ds, axis=1)
        ok = np.isfinite(ds[np.arange(len(g)), j])
        out.loc[g.index] = np.where(ok, g["trackId"].to_numpy()[j], -1)
    return out


def _refuse_build_folder(path: Path) -> None:
    """A build (or dataset) folder is not a recording: name its recordings, as ``dtdata render`` does."""
    if not path.is_dir() or (path / "tracks.parquet").is_file():
        return
    subs = sorted(p.name for p in path.iterdir() if p.is_dir() and (p / "tracks.parquet").is_file())
    if subs:
        more = f" and {len(subs) - 8} more" if len(subs) > 8 else ""
        raise UsageError(
            f"{path}: is a build folder; expected one of its recordings, e.g. {path / subs[0]} "
            f"(recordings: {', '.join(subs[:8])}{more})"
        )


def _read_truth(path: Path) -> pd.DataFrame:
    """The ground-truth table, or an InputError that says what the file is not."""
    try:
        table = pq.read_table(path)
    except Exception:  # noqa: BLE001 - pyarrow raises several types for a file that is not Parquet
        size = path.stat().st_size
        what = "an empty file (0 bytes)" if size == 0 else "not a Parquet file"
        raise InputError(
            f"{path}: cannot read the ground truth: {what}; "
            "expected truth.parquet from dtdata synth"
        ) from None
    missing = [c for c in TRUTH_COLUMNS if c not in table.column_names]
    if missing:
        raise InputError(
            f"{path}: not a ground-truth table: no column {', '.join(missing)}; expected truth.parquet from dtdata synth"
        )
    return table.to_pandas()


def evaluate_kinematics(
    recording: str | Path,
    truth: str | Path | None = None,
    max_distance_m: float = 2.0,
    min_track_seconds: float = 0.0,
) -> dict[str, Any]:
    """Compare a built recording with a synthetic flight's ``truth.parquet``.

    Args:
        recording: A recording folder of a build.
        truth: The truth table; default: the one named in the manifest.
        max_distance_m: Gate for matching a row to a true vehicle.
        min_track_seconds: Leave out predicted tracks shorter than this
            from the error statistics (speed, acceleration, lane and
            preceding vehicle); found counts use every track.

    Returns:
        A dict of metrics: ``trueVehicles``, ``foundVehicles``,
        ``foundFraction``, ``rowRecall``, ``rowPrecision``,
        ``positionErrorMedianM``, ``positionErrorP95M``,
        ``speedErrorMedianKmh``, ``speedErrorP95Kmh``, ``speedBiasKmh``,
        ``speedRmseKmh``, ``accelerationRmse`` (m/s², norm of the vector
        error), ``headingErrorMedianDeg``, ``laneIdAccuracy`` (share of
        matched rows whose laneId equals the true lane number; a null
        laneId counts as wrong), ``laneIdCoverage`` (share of matched rows
        with a laneId),
        ``precedingIdAccuracy`` (share of matched rows whose precedingId is
        the true preceding vehicle among the fully visible ones, both
        "none" counting as agreement).

    Raises:
        InputError: No truth can be found or read, or it lacks a column.
        UsageError: ``recording`` is a build folder, not one of its recordings.
    """
    recording = Path(recording)
    _refuse_build_folder(recording)
    tables = load(recording)
    if truth is None:
        manifest = recording / "manifest.json"
        info = json.loads(manifest.read_text()) if manifest.is_file() else {}
        named = ((info.get("inputs") or {}).get("truth") or {}).get("path")
        if not named:
            raise InputError(f"{recording}: no ground truth named in manifest.json; pass --truth")
        truth = Path(named)
    truth = Path(truth)
    if not truth.is_file():
        raise InputError(f"{truth}: ground truth file not found")
    gt = _read_truth(truth)
    rec = tables.recordingMeta.iloc[0]
    offset = int(round(float(rec["videoStart"]) * float(rec["frameRate"])))
    pred = tables.tracks.copy()
    pred["frame"] = pred["frame"] + offset
    hi = offset + int(rec["numFrames"]) - 1
    gt = gt[(gt["frame"] >= offset) & (gt["frame"] <= hi)]
    full = gt[gt["visibility"] >= _FULLY_VISIBLE]
    pred_in = pred[pred["bboxLeft"].notna()]
    m = match_rows(pred_in, full, max_distance_m)
    matched_truth = full.loc[m["truth_index"]]
    matched_pred = pred_in.loc[m["pred_index"]]
    vis_counts = full.groupby("trackId").size()
    counted = vis_counts[vis_counts >= _MIN_VISIBLE_FRAMES]
    hit_counts = matched_truth.groupby("trackId").size().reindex(counted.index, fill_value=0)
    found = int((hit_counts >= 0.5 * counted).sum())
    # Error statistics over tracks long enough to judge.
    # A track's length is its span of whole boxes (rows cut by the border are not measurements).
    measured = pred_in[~pred_in["atBorder"].astype(bool)] if "atBorder" in pred_in else pred_in
    long_ids = measured.groupby("trackId").size()
    long_ids = set(long_ids.index[long_ids >= min_track_seconds * float(rec["frameRate"])])
    keep = matched_pred["trackId"].isin(long_ids).to_numpy()
    m_long = m[keep]
    matched_truth, matched_pred = matched_truth[keep], matched_pred[keep]
    lane_acc = float("nan")
    lane_cov = float("nan")
    prec_acc = float("nan")
    if "laneIndex" in full.columns and len(matched_pred):
        lane_acc = float(np.mean(matched_pred["laneId"].fillna(-1).to_numpy() == matched_truth["laneIndex"].to_numpy()))
        lane_cov = float(matched_pred["laneId"].notna().mean())
        true_prec = truth_preceding(full)
        to_truth = {
            (int(f), int(t)): int(g)
            for f, t, g in zip(pred_in.loc[m["pred_index"], "frame"], pred_in.loc[m["pred_index"], "trackId"], full.loc[m["truth_index"], "trackId"], strict=True)
        }
        pp = matched_pred["precedingId"].to_numpy()
        fr = matched_pred["frame"].to_numpy()
        mapped = np.array(
            [-1 if pd.isna(p) else to_truth.get((int(f), int(p)), -2) for f, p in zip(fr, pp, strict=True)]
        )
        prec_acc = float(np.mean(mapped == true_prec.loc[matched_truth.index].to_numpy()))
    speed_err = (matched_pred["speed"].to_numpy() - matched_truth["speed"].to_numpy()) * 3.6
    acc_err = np.hypot(
        matched_pred["xAcceleration"].to_numpy() - matched_truth["xAcceleration"].to_numpy(),
        matched_pred["yAcceleration"].to_numpy() - matched_truth["yAcceleration"].to_numpy(),
    )
    head_err = _angle_diff(matched_pred["heading"].to_numpy(), matched_truth["heading"].to_numpy())
    m_all = match_rows(pred_in, gt, max_distance_m)

    def q(a: np.ndarray, p: float) -> float:
        return float(np.percentile(a, p)) if len(a) else float("nan")

    return {
        "trueVehicles": int(len(counted)),
        "foundVehicles": found,
        "foundFraction": found / len(counted) if len(counted) else float("nan"),
        "rowRecall": len(m) / len(full) if len(full) else float("nan"),
        "rowPrecision": len(m_all) / len(pred_in) if len(pred_in) else float("nan"),
        "positionErrorMedianM": q(m_long["distance"].to_numpy(), 50),
        "positionErrorP95M": q(m_long["distance"].to_numpy(), 95),
        "speedErrorMedianKmh": q(np.abs(speed_err), 50),
        "speedErrorP95Kmh": q(np.abs(speed_err), 95),
        "speedBiasKmh": float(np.mean(speed_err)) if len(speed_err) else float("nan"),
        "speedRmseKmh": float(np.sqrt(np.mean(speed_err**2))) if len(speed_err) else float("nan"),
        "accelerationRmse": float(np.sqrt(np.mean(acc_err**2))) if len(acc_err) else float("nan"),
        "headingErrorMedianDeg": q(head_err, 50),
        "matchedRows": int(len(matched_pred)),
        "laneIdAccuracy": lane_acc,
        "laneIdCoverage": lane_cov,
        "precedingIdAccuracy": prec_acc,
    }
