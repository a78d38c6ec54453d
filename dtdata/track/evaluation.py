"""Tracking metrics: CLEAR-MOT and identity metrics (motmetrics) and HOTA.

:func:`evaluate_tracks` compares predicted tracks with ground truth frame by
frame, in the image (IoU of boxes) or on the ground plane (distance in
metres):

- CLEAR-MOT and identity metrics come from py-motmetrics: dtdata computes
  the distance matrix of every frame itself (``1 - IoU`` in the image,
  metres on the ground; pairs beyond the threshold cannot match) and feeds
  ``MOTAccumulator.update``. ``motp`` is therefore the mean ``1 - IoU``
  of matched pairs in the image, and the mean distance in metres on the
  ground (lower is better, as in motmetrics).
- HOTA, DetA and AssA come from :func:`dtdata.track.hota.hota`, on the
  similarity ``IoU`` in the image and ``max(0, 1 - d / (2 * threshold))``
  on the ground, so that HOTA's alpha = 0.5 level is the same gate as the
  CLEAR threshold (the default 1 m gives TrackEval's 2 m zero-distance).

Ground-truth rows marked "ignore" (MOTChallenge ``conf == 0``) or less
visible than ``min_visibility`` are not counted: predictions matched to them
are removed, as the MOTChallenge benchmark does with distractors.

Example:
    >>> from dtdata.track.readers import read_tracks
    >>> m = evaluate_tracks(read_tracks("gt.txt", "gt"), read_tracks("pred.txt"))  # doctest: +SKIP
    >>> round(m["idf1"], 3)  # doctest: +SKIP
    0.934
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from typing import Any

import numpy as np
import pandas as pd
from scipy.optimize import linear_sum_assignment

from dtdata.boxes import iou_matrix
from dtdata.errors import InputError, UsageError
from dtdata.track.hota import hota_arrays, summarize
from dtdata.track.readers import TrackRows

__all__ = ["evaluate_tracks", "evaluate_many", "METRICS"]

#: Metric keys in the order they are printed; ``id_switch_frames`` follows.
METRICS = [
    "hota",
    "deta",
    "assa",
    "detre",
    "detpr",
    "assre",
    "asspr",
    "loca",
    "mota",
    "motp",
    "idf1",
    "idp",
    "idr",
    "recall",
    "precision",
    "num_gt_tracks",
    "num_pred_tracks",
    "mostly_tracked",
    "partially_tracked",
    "mostly_lost",
    "num_false_positives",
    "num_misses",
    "num_switches",
    "num_fragmentations",
    "num_matches",
    "num_gt_rows",
    "num_pred_rows",
]

_MM_KEYS = {
    "mota": "mota",
    "motp": "motp",
    "idf1": "idf1",
    "idp": "idp",
    "idr": "idr",
    "recall": "recall",
    "precision": "precision",
    "num_unique_objects": "num_gt_tracks",
    "mostly_tracked": "mostly_tracked",
    "partially_tracked": "partially_tracked",
    "mostly_lost": "mostly_lost",
    "num_false_positives": "num_false_positives",
    "num_misses": "num_misses",
    "num_switches": "num_switches",
    "num_fragmentations": "num_fragmentations",
    "num_matches": "num_matches",
}




class _Space:
    """Similarity and CLEAR distance of one evaluation space."""

    def __init__(self, space: str, threshold: float) -> None:
        if space not in ("image", "ground"):
            raise UsageError(f"space: expected 'image' or 'ground', got {space!r}")
        if not threshold > 0 or (space == "image" and threshold > 1):
            want = "an IoU in (0, 1]" if space == "image" else "a distance in metres > 0"
            raise UsageError(f"threshold: expected {want}, got {threshold!r}")
        self.space = space
        self.threshold = threshold

    def columns(self) -> list[str]:
        return ["x1", "y1", "x2", "y2"] if self.space == "image" else ["gx", "gy"]

    def similarity(self, g: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(HOTA similarity in [0, 1], CLEAR distance with NaN beyond the threshold)."""
        if self.space == "image":
            iou = iou_matrix(g, p)
            dist = 1.0 - iou
            return iou, np.where(iou < self.threshold, np.nan, dist)
        d = np.linalg.norm(g[:, None, :] - p[None, :, :], axis=2)
        sim = np.maximum(0.0, 1.0 - d / (2.0 * self.threshold))
        return sim, np.where(d > self.threshold, np.nan, d)

    def gate(self, sim: np.ndarray) -> np.ndarray:
        """Pairs that count as a match for removing predictions on ignored truth."""
        return sim >= (self.threshold if self.space == "image" else 0.5)


def _usable(rows: TrackRows, space: _Space, what: str) -> TrackRows:
    """Rows that have what the space needs.

    dtdata tables carry interpolated rows (gaps filled by the smoother) with
    a ground position but no pixel box; they are left out of an image-space
    evaluation. A source where no row has what is needed is an error.
    """
    if not len(rows.df):
        return rows
    ok = np.isfinite(rows.df[space.columns()].to_numpy()).all(axis=1)
    if ok.all():
        return rows
    if not ok.any():
        kind = "pixel boxes" if space.space == "image" else "ground positions (xCenter, yCenter in metres)"
        raise InputError(
            f"{rows.source}: row {int(rows.df.row.iloc[0])}: {what} has no {kind}; "
            f"expected them for --space {space.space}"
        )
    return TrackRows(rows.source, rows.df[ok].reset_index(drop=True), rows.num_frames)


def _frames(
    gt: pd.DataFrame, pred: pd.DataFrame, space: _Space
) -> Iterator[tuple[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
    """Per frame: frame, gt ids, pred ids, similarity, CLEAR distances (ignored truth handled)."""
    cols = space.columns()
    g_groups = {f: d for f, d in gt.groupby("frame", sort=False)}
    p_groups = {f: d for f, d in pred.groupby("frame", sort=False)}
    for f in sorted(set(g_groups) | set(p_groups)):
        g = g_groups.get(f, gt.iloc[:0])
        p = p_groups.get(f, pred.iloc[:0])
        gv, pv = g[cols].to_numpy(np.float64), p[cols].to_numpy(np.float64)
        sim, dist = space.similarity(gv, pv) if len(g) and len(p) else (np.zeros((len(g), len(p))),) * 2
        ign = g["ignore"].to_numpy(bool)
        if ign.any():
            keep_p = np.ones(len(p), bool)
            if len(p):
                # Match against all truth; predictions that land on ignored truth are dropped.
                r, c = linear_sum_assignment(-sim)
                hit = space.gate(sim[r, c]) & ign[r]
                keep_p[c[hit]] = False
            sim, dist = sim[~ign][:, keep_p], dist[~ign][:, keep_p]
            g, p = g[~ign], p[keep_p]
        yield int(f), g["id"].to_numpy(), p["id"].to_numpy(), sim, dist


def _mark_ignored(gt: TrackRows, min_visibility: float) -> pd.DataFrame:
    df = gt.df.copy()
    df["ignore"] = df["ignore"].to_numpy(bool) | (df["visibility"].to_numpy() < min_visibility)
    return df


def _accumulate(
    gt: TrackRows, pred: TrackRows, space: _Space, min_visibility: float
) -> tuple[Any, list[tuple[np.ndarray, np.ndarray, np.ndarray]], int, int]:
    import motmetrics as mm

    gt = _usable(gt, space, "ground truth")
    pred = _usable(pred, space, "prediction")
    g = _mark_ignored(gt, min_visibility)
    acc = mm.MOTAccumulator(auto_id=False)
    frames: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    n_gt = n_pred = 0
    for f, gid, pid, sim, dist in _frames(g, pred.df, space):
        acc.update(gid, pid, dist if len(gid) and len(pid) else np.empty((0, 0)), frameid=f)
        frames.append((gid, pid, sim))
        n_gt += len(gid)
        n_pred += len(pid)
    return acc, frames, n_gt, n_pred


def _switch_frames(acc: Any) -> list[dict[str, int]]:
    ev = acc.mot_events
    sw = ev[ev.Type == "SWITCH"]
    return [
        {"frame": int(idx[0]), "gt_id": int(r.OId), "pred_id": int(r.HId)}
        for idx, r in zip(sw.index, sw.itertuples(), strict=True)
    ]


def _clear(accs: Sequence[Any], names: Sequence[str]) -> pd.DataFrame:
    import motmetrics as mm

    mh = mm.metrics.create()
    wanted = [*_MM_KEYS, "num_unique_objects"]
    wanted = list(dict.fromkeys(wanted))
    return mh.compute_many(list(accs), metrics=wanted, names=list(names), generate_overall=len(accs) > 1)


def evaluate_many(
    pairs: Sequence[tuple[TrackRows, TrackRows]],
    space: str = "image",
    threshold: float | None = None,
    min_visibility: float = 0.0,
) -> dict[str, dict[str, Any]]:
    """Metrics of several sequences and, when there are several, ``"overall"``.

    Args:
        pairs: ``(ground truth, prediction)`` per sequence.
        space: ``"image"`` (IoU of pixel boxes) or ``"ground"`` (metres).
        threshold: Smallest IoU (image, default 0.5) or largest distance in
            metres (ground, default 1.0) for a match.
        min_visibility: Ground truth less visible than this is ignored.

    Returns:
        Sequence name (the prediction's path) -> metrics
        as in :func:`evaluate_tracks`.
    """
    sp = _Space(space, threshold if threshold is not None else (0.5 if space == "image" else 1.0))
    accs, names, hotas, counts, switches = [], [], [], [], []
    for gt, pred in pairs:
        acc, frames, n_gt, n_pred = _accumulate(gt, pred, sp, min_visibility)
        accs.append(acc)
        name = str(pred.source)
        while name in names:
            name += "'"
        names.append(name)
        hotas.append(hota_arrays(frames))
        counts.append((n_gt, n_pred, gt.df["id"].nunique(), pred.df["id"].nunique()))
        switches.append(_switch_frames(acc))
    clear = _clear(accs, names)
    out: dict[str, dict[str, Any]] = {}
    for k, name in enumerate(names):
        out[name] = _result(clear.loc[name], summarize(hotas[k]), counts[k], switches[k], sp)
    if len(pairs) > 1:
        combined = _combine_hota(hotas)
        total = tuple(sum(c[i] for c in counts) for i in range(4))
        all_sw = [dict(s, sequence=names[k]) for k, sw in enumerate(switches) for s in sw]
        out["overall"] = _result(clear.loc["OVERALL"], summarize(combined), total, all_sw, sp)
    return out


def evaluate_tracks(
    gt: TrackRows,
    pred: TrackRows,
    space: str = "image",
    threshold: float | None = None,
    min_visibility: float = 0.0,
) -> dict[str, Any]:
    """Tracking metrics of one sequence.

    Args:
        gt: Ground-truth tracks (see :func:`dtdata.track.readers.read_tracks`).
        pred: Predicted tracks, same frame numbering.
        space: ``"image"`` or ``"ground"``.
        threshold: IoU (image, default 0.5) or metres (ground, default 1.0).
        min_visibility: Ground truth less visible than this is ignored.

    Returns:
        The keys of :data:`METRICS` (rates in [0, 1], counts as integers,
        ``motp`` as ``1 - IoU`` or metres), plus ``id_switch_frames``: one
        ``{"frame", "gt_id", "pred_id"}`` per identity switch (0-based
        frames), and ``space``, ``threshold``.

    Example:
        >>> m = evaluate_tracks(gt, pred, space="ground", threshold=1.0)  # doctest: +SKIP
    """
    return next(iter(evaluate_many([(gt, pred)], space, threshold, min_visibility).values()))


def _result(
    row: pd.Series, h: dict[str, float], counts: tuple[int, ...], switches: list[dict[str, Any]], sp: _Space
) -> dict[str, Any]:
    out: dict[str, Any] = dict(h)
    for mm_key, key in _MM_KEYS.items():
        v = row[mm_key]
        out[key] = int(v) if key.startswith(("num_", "mostly", "partially")) else float(v)
    out["num_gt_rows"], out["num_pred_rows"] = int(counts[0]), int(counts[1])
    out["num_pred_tracks"] = int(counts[3])
    ordered: dict[str, Any] = {k: out[k] for k in METRICS}
    ordered.update({k: v for k, v in out.items() if k not in ordered})
    ordered["id_switch_frames"] = switches
    ordered["space"] = sp.space
    ordered["threshold"] = sp.threshold
    return ordered


def _combine_hota(parts: Sequence[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """Combine per-alpha HOTA counts over sequences as TrackEval does (weights: TP)."""
    out = {k: sum(p[k] for p in parts) for k in ("tp", "fn", "fp")}
    w = out["tp"]
    for k in ("assa", "assre", "asspr"):
        out[k] = sum(p[k] * p["tp"] for p in parts) / np.maximum(1e-10, w)
    out["loca"] = sum(p["loca"] * p["tp"] for p in parts) / np.maximum(1e-10, w)
    return out
