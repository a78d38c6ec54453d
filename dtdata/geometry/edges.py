"""Which edges of a box to trust: a track's boxes against each other, before the footprint is kept."""

from __future__ import annotations

import numpy as np

from dtdata.geometry.ground import (
    FIT_DROPS,
    CameraGeometry,
    FootprintFits,
    refit_without_edge,
)
from dtdata.types import TrackedBoxes

# A doubtful box's edge is left out when this far (px) from where the track's whole boxes put it.
_EDGE_OFF_PX = 2.0


# A box whose fitted length exceeds its track's usual length by this much (m, or share of
# that length) may hold a neighbour's piece at one end (resolve_lengths); fitted lengths
# within _SAME_LENGTH_M of each other count as the same length.
_LONG_BY_M = 1.0


_LONG_BY_SHARE = 0.15


_SAME_LENGTH_M = 0.25


# ... if it is this much wider in the picture (px, or share) than the track's boxes of the
# usual length predict; its refit is kept when it leaves at most this misfit (an edge 3 px off).
_WIDER_BY_PX = 6.0


_WIDER_BY_SHARE = 0.08


_REFIT_MAX_COST = 9.0


# Whole boxes of the track nearest in time that say where its edges are.
_EDGE_REFERENCE_BOXES = 10


# The noise of a measured position grows by this multiple of how far the
# box's fitted size is from the vehicle's (the fit pulls sizes towards the
# class prior, so the box itself differs by more).
_SIZE_NOISE_SHARE = 2.0


def size_noise(dims: np.ndarray, base: float) -> np.ndarray:
    """Noise of each measured position from how far its box's fitted size is from the track's.

    A box whose fitted size differs from the vehicle's (a piece missing or a
    neighbour joined) has its centre off by part of that: it counts as a
    less certain measurement.
    """
    if len(dims) < 3:
        return np.full(len(dims), float(base))
    dev = np.abs(dims[:, :2] - np.median(dims[:, :2], axis=0)).max(axis=1)
    return np.hypot(base, _SIZE_NOISE_SHARE * dev)


def reaches_below(tracked: TrackedBoxes) -> np.ndarray:
    """Per box: does its bottom edge reach into the box of another vehicle below it?

    True when another track's box of the same frame starts inside the box's
    lower half and ends below it, the two overlapping across at least half
    the narrower width.
    """
    hit = np.zeros(len(tracked.frame), bool)
    order = np.argsort(tracked.frame, kind="stable")
    starts = np.flatnonzero(np.diff(tracked.frame[order], prepend=-1))
    for rows in np.split(order, starts[1:]):
        if len(rows) < 2:
            continue
        b, tid = tracked.boxes_ref[rows], tracked.track_id[rows]
        # Pairs (box i, other box j) of the frame.
        across = np.minimum(b[:, None, 2], b[None, :, 2]) - np.maximum(b[:, None, 0], b[None, :, 0])
        width = b[:, 2] - b[:, 0]
        wide = across >= 0.5 * np.minimum(width[:, None], width[None, :])
        mid = 0.5 * (b[:, 1] + b[:, 3])
        reach = (b[None, :, 3] > b[:, None, 3]) & (b[None, :, 1] < b[:, None, 3]) & (b[None, :, 1] > mid[:, None])
        hit[rows] = np.any(wide & reach & (tid[:, None] != tid[None, :]), axis=1)
    return hit


def resolve_edges(
    fits: FootprintFits,
    reaches_below: np.ndarray,
    boxes: np.ndarray | None = None,
    frames: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """One footprint fit per box: the footprint centres (N, 2) and fitted sizes (N, 3).

    Where a box is best explained with one of its edges left out, one box
    alone cannot tell which: without the top or without the bottom edge fit
    about equally well, a vehicle's height apart on the ground, and the
    lower misfit of the two picks at random. Seen obliquely, its bottom
    edge may reach into the box of a vehicle below it in the picture: that
    vehicle is nearer the camera and hides what lies behind it, so the
    strip they share is its roof, joined to the blob of the vehicle behind,
    and the bottom edge is left out. Otherwise the track tells: with
    ``boxes`` and ``frames``, the top and bottom edges of the box are
    compared with where the track's whole boxes (those best explained by
    all four edges) put them at that frame, and an edge that is off by
    more than ``_EDGE_OFF_PX`` and by more than twice the other is left
    out. A box that neither rule settles keeps all four edges (its fit
    lies between the two).
    """
    rows = np.arange(len(fits.best))
    choice = np.zeros(len(rows), np.int64)
    doubtful = fits.best != 0
    choice[doubtful & reaches_below] = FIT_DROPS.index(3)
    if boxes is not None and frames is not None:
        ask = np.flatnonzero(doubtful & ~reaches_below)
        pred = edges_from_whole_boxes(boxes, frames, ~doubtful, ask)
        top, bottom = np.abs(boxes[ask, 1] - pred[:, 1]), np.abs(boxes[ask, 3] - pred[:, 3])
        known = np.isfinite(pred[:, 1])
        choice[ask[known & (top > _EDGE_OFF_PX) & (top > 2 * bottom)]] = FIT_DROPS.index(1)
        choice[ask[known & (bottom > _EDGE_OFF_PX) & (bottom > 2 * top)]] = FIT_DROPS.index(3)
    return fits.xy[rows, choice], fits.dims[rows, choice]


def usual_length(lengths: np.ndarray) -> float:
    """The length most of a track's fits agree on: the median of those near the densest place."""
    grid = np.linspace(lengths.min(), lengths.max(), 200)
    near = np.abs(lengths[None, :] - grid[:, None]) <= _SAME_LENGTH_M
    densest = float(grid[int(np.argmax(near.sum(axis=1)))])
    return float(np.median(lengths[np.abs(lengths - densest) <= _SAME_LENGTH_M]))


def resolve_lengths(
    camera: CameraGeometry,
    boxes_u: np.ndarray,
    boxes_ref: np.ndarray,
    frames: np.ndarray,
    heading: np.ndarray,
    xy: np.ndarray,
    dims: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Refit the boxes of one track that a neighbour's piece makes too long at one end.

    A vehicle driving beside or just ahead of another (seen obliquely, a car
    in the next lane whose roof touches the far vehicle's side in the
    picture) is now and then one blob with it: the box runs past the
    vehicle at one end, and the fit, which always keeps the left and right
    edges, takes it for a longer vehicle and moves its centre by up to half
    the extra length. The vehicle's length is the one most of the track's
    fits agree on (:func:`usual_length`). A box whose fit is longer by more
    than ``_LONG_BY_M`` (or ``_LONG_BY_SHARE`` of it), and which is at least
    ``_WIDER_BY_PX`` (or ``_WIDER_BY_SHARE``) wider in the picture than the
    track's boxes of the usual length put it at its frame (the line through
    the ten nearest in time, as in :func:`resolve_edges`), is refitted
    without the side edge that is off by more than ``_EDGE_OFF_PX`` and by
    more than twice the other, with the track's usual size
    (:func:`dtdata.geometry.ground.refit_without_edge`); the refit is kept when its
    misfit is at most ``_REFIT_MAX_COST`` (a box wrong in another edge too
    keeps its fit). Only longer boxes are refitted: a track joined with a
    neighbour for most of its life has the joined length as its usual one,
    and its shorter boxes are the right ones.
    """
    n = len(frames)
    if n <= _EDGE_REFERENCE_BOXES:
        return xy, dims
    length = usual_length(dims[:, 0])
    width, height = (float(v) for v in np.median(dims[:, 1:], axis=0))
    long = dims[:, 0] - length > max(_LONG_BY_M, _LONG_BY_SHARE * length)
    if not long.any() or (~long).sum() < _EDGE_REFERENCE_BOXES:
        return xy, dims
    ask = np.flatnonzero(long)
    pred = edges_from_whole_boxes(boxes_ref, frames, ~long, ask)
    left, right = np.abs(boxes_ref[ask, 0] - pred[:, 0]), np.abs(boxes_ref[ask, 2] - pred[:, 2])
    expected = pred[:, 2] - pred[:, 0]
    wider = np.abs(boxes_ref[ask, 2] - boxes_ref[ask, 0] - expected) >= np.maximum(_WIDER_BY_PX, _WIDER_BY_SHARE * expected)
    xy, dims = xy.copy(), dims.copy()
    for edge, off, other in ((0, left, right), (2, right, left)):
        rows = ask[wider & (off > _EDGE_OFF_PX) & (off > 2 * other)]
        if len(rows) == 0:
            continue
        usual = np.tile((length, width, height), (len(rows), 1))
        fit_xy, fit_dims, cost = refit_without_edge(camera, boxes_u[rows], heading[rows], usual, xy[rows], edge)
        good = cost <= _REFIT_MAX_COST
        xy[rows[good]], dims[rows[good]] = fit_xy[good], fit_dims[good]
    return xy, dims


def edges_from_whole_boxes(boxes: np.ndarray, frames: np.ndarray, whole: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """Where a track's whole boxes put the four edges of boxes ``rows`` at their frames (len(rows), 4).

    A straight line through each edge of the ``_EDGE_REFERENCE_BOXES``
    whole boxes nearest in time; NaN when the track has fewer whole boxes.
    """
    k = _EDGE_REFERENCE_BOXES
    out = np.full((len(rows), 4), np.nan)
    if whole.sum() < k:
        return out
    wf, wb = frames[whole].astype(np.float64), boxes[whole]  # frames increase along a track
    for n, f in enumerate(frames[rows]):
        # The k nearest in time lie among the k on either side of the frame.
        at = int(np.searchsorted(wf, f))
        lo = max(0, at - k)
        near = lo + np.argsort(np.abs(wf[lo : at + k] - f), kind="stable")[:k]
        if np.ptp(wf[near]) > 0:
            slope, icpt = np.polyfit(wf[near], wb[near], 1)
            out[n] = slope * f + icpt
        else:
            out[n] = wb[near].mean(axis=0)
    return out
