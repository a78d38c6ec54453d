"""HOTA: higher order tracking accuracy (Luiten et al., IJCV 2021).

HOTA balances detection and association. For each localisation threshold
``alpha`` in 0.05, 0.10, ..., 0.95, true and predicted boxes are matched per
frame (Hungarian assignment on similarity weighted by how well the two
identities agree over the whole sequence), giving true positives, misses and
false positives (DetA) and, for every matched pair, how much of the two
identities' lives overlap (AssA). ``HOTA(alpha) = sqrt(DetA * AssA)``; the
reported figure is the mean over the 19 thresholds. The computation follows
TrackEval's reference implementation, so the numbers are comparable with
published HOTA values.

The input is a list of frames, each holding the true ids, the predicted ids
and a similarity matrix in [0, 1] (IoU in the image, ``1 - d / d0`` on the
ground plane).

Example:
    >>> import numpy as np
    >>> frames = [(np.array([1]), np.array([7]), np.array([[0.9]]))]
    >>> round(hota(frames)["hota"], 3)  # similarity 0.9 passes 18 of the 19 thresholds
    0.947
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.optimize import linear_sum_assignment

__all__ = ["ALPHAS", "hota", "hota_arrays", "summarize", "FrameSimilarity"]

#: Localisation thresholds over which HOTA is averaged.
ALPHAS = np.arange(0.05, 0.99, 0.05)

_EPS = np.finfo("float").eps

#: ``(true ids, predicted ids, similarity)`` of one frame; similarity has shape
#: ``(len(true ids), len(predicted ids))`` with values in [0, 1].
FrameSimilarity = tuple[np.ndarray, np.ndarray, np.ndarray]


def _dense_ids(frames: Sequence[FrameSimilarity]) -> tuple[list[np.ndarray], list[np.ndarray], int, int]:
    gt_all = np.unique(np.concatenate([np.asarray(f[0]) for f in frames] or [np.zeros(0)]))
    pr_all = np.unique(np.concatenate([np.asarray(f[1]) for f in frames] or [np.zeros(0)]))
    gts = [np.searchsorted(gt_all, np.asarray(f[0])) for f in frames]
    prs = [np.searchsorted(pr_all, np.asarray(f[1])) for f in frames]
    return gts, prs, len(gt_all), len(pr_all)


def hota(frames: Sequence[FrameSimilarity]) -> dict[str, float]:
    """HOTA, DetA, AssA and their parts over one sequence.

    Args:
        frames: One ``(true ids, predicted ids, similarity)`` per frame.
            Frames in which neither side has a box may be left out.

    Returns:
        ``hota``, ``deta``, ``assa``, ``detre``, ``detpr``, ``assre``,
        ``asspr``, ``loca`` (each the mean over :data:`ALPHAS`), and
        ``hota_tp``, ``hota_fn``, ``hota_fp`` (summed over alphas, as TrackEval
        reports them).

    Example:
        >>> import numpy as np
        >>> hota([(np.array([1, 2]), np.array([1]), np.array([[1.0], [0.0]]))])["deta"]
        0.5
    """
    return summarize(hota_arrays(frames))


def hota_arrays(frames: Sequence[FrameSimilarity]) -> dict[str, np.ndarray]:
    """Per-alpha counts and scores (``tp``, ``fn``, ``fp``, ``assa``, ``assre``,
    ``asspr``, ``loca``; arrays over :data:`ALPHAS`) behind :func:`hota`.

    Sequences combine by summing ``tp``, ``fn``, ``fp`` and weighting the
    scores by ``tp``, as TrackEval does.
    """
    gts, prs, n_gt, n_pr = _dense_ids(frames)
    sims = [np.asarray(f[2], dtype=np.float64).reshape(len(g), len(p)) for f, g, p in zip(frames, gts, prs, strict=True)]
    na = len(ALPHAS)
    tp, fn, fp, loc = np.zeros(na), np.zeros(na), np.zeros(na), np.zeros(na)
    total_gt = sum(len(g) for g in gts)
    total_pr = sum(len(p) for p in prs)
    if total_pr == 0 or total_gt == 0:
        fn[:] = total_gt
        fp[:] = total_pr
        zeros = 1.0 if total_gt == total_pr == 0 else 0.0
        full = np.full(na, zeros)
        return {"tp": tp, "fn": fn, "fp": fp, "assa": full, "assre": full, "asspr": full, "loca": np.ones(na)}

    # Pass 1: how strongly each true identity and each predicted identity go together.
    potential = np.zeros((n_gt, n_pr))
    gt_count = np.zeros((n_gt, 1))
    pr_count = np.zeros((1, n_pr))
    for g, p, s in zip(gts, prs, sims, strict=True):
        if len(g) and len(p):
            denom = s.sum(0)[None, :] + s.sum(1)[:, None] - s
            s_iou = np.zeros_like(s)
            ok = denom > _EPS
            s_iou[ok] = s[ok] / denom[ok]
            potential[g[:, None], p[None, :]] += s_iou
        gt_count[g] += 1
        pr_count[0, p] += 1
    global_score = potential / (gt_count + pr_count - potential)

    # Pass 2: matches per frame for every alpha.
    matches = np.zeros((na, n_gt, n_pr))
    for g, p, s in zip(gts, prs, sims, strict=True):
        if len(g) == 0:
            fp += len(p)
            continue
        if len(p) == 0:
            fn += len(g)
            continue
        score = global_score[g[:, None], p[None, :]] * s
        rows, cols = linear_sum_assignment(-score)
        matched_sim = s[rows, cols]
        for a, alpha in enumerate(ALPHAS):
            keep = matched_sim >= alpha - _EPS
            r, c = rows[keep], cols[keep]
            k = len(r)
            tp[a] += k
            fn[a] += len(g) - k
            fp[a] += len(p) - k
            if k:
                loc[a] += s[r, c].sum()
                matches[a, g[r], p[c]] += 1

    assa, assre, asspr = np.zeros(na), np.zeros(na), np.zeros(na)
    for a in range(na):
        m = matches[a]
        ass = m / np.maximum(1, gt_count + pr_count - m)
        assa[a] = (m * ass).sum() / max(1, tp[a])
        assre[a] = (m * (m / np.maximum(1, gt_count))).sum() / max(1, tp[a])
        asspr[a] = (m * (m / np.maximum(1, pr_count))).sum() / max(1, tp[a])
    loca = np.maximum(1e-10, loc) / np.maximum(1e-10, tp)
    return {"tp": tp, "fn": fn, "fp": fp, "assa": assa, "assre": assre, "asspr": asspr, "loca": loca}


def summarize(a: dict[str, np.ndarray]) -> dict[str, float]:
    """The figures :func:`hota` reports, from :func:`hota_arrays` output."""
    tp, fn, fp, assa = a["tp"], a["fn"], a["fp"], a["assa"]
    assre, asspr, loca = a["assre"], a["asspr"], a["loca"]
    detre = tp / np.maximum(1, tp + fn)
    detpr = tp / np.maximum(1, tp + fp)
    deta = tp / np.maximum(1, tp + fn + fp)
    h = np.sqrt(deta * assa)
    return {
        "hota": float(h.mean()),
        "deta": float(deta.mean()),
        "assa": float(assa.mean()),
        "detre": float(detre.mean()),
        "detpr": float(detpr.mean()),
        "assre": float(assre.mean()),
        "asspr": float(asspr.mean()),
        "loca": float(loca.mean()),
        "hota_tp": float(tp.sum()),
        "hota_fn": float(fn.sum()),
        "hota_fp": float(fp.sum()),
    }
