"""The background of a flight in reference pixels: per-pixel mode (default) or median of sampled frames.

Takes frames already warped into the reference frame (with, per frame, the
mask of what it shows there) and gives one BGR picture. The modal background
takes the most frequent grey level and, among those samples, the most
frequent colour, so a queue of different vehicles standing more than half the
time, or a vehicle as bright as the road but of another colour, does not
enter it. Both work in strips of rows to bound memory on 4K frames.
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

Valid = Sequence[np.ndarray | None]


# Rows per strip when taking the median, to bound memory on 4K frames.
_STRIP_ROWS = 64


# Bins of each colour difference in the modal background: red - blue in bins of
# 32 levels and 2 green - red - blue in bins of 64 (the shifts in modal_background).
_CHROMA_BINS = 16


def _covered(valid: Valid | None, n: int, rows: slice, shape: tuple[int, int]) -> np.ndarray | None:
    """(N, rows, w) bool: which samples show each pixel of a strip (all where none does); None: all."""
    if valid is None or all(v is None for v in valid):
        return None
    if len(valid) != n:
        raise ValueError(f"background: {len(valid)} valid masks for {n} frames")
    ok = np.stack([np.ones(shape, bool) if v is None else v[rows] > 0 for v in valid])
    ok |= ~ok.any(axis=0)[None]
    return ok


def _modal_window(b: np.ndarray, nb: int, small: type) -> np.ndarray:
    """Samples (N, rows, w) within one bin of the most frequent window of three bins.

    ``b``: each sample's bin in ``[0, nb)``, or ``nb + 1`` for samples that
    do not count (never near the mode).
    """
    # Samples per bin and pixel (bins shifted by one: an empty bin on each side).
    px = b[0].size
    slot = (b.reshape(len(b), -1).astype(np.intp) + 1) * px + np.arange(px)
    counts = np.bincount(slot.ravel(), minlength=(nb + 3) * px).reshape(nb + 3, *b.shape[1:])
    counts = counts.astype(small)
    window = counts[:nb] + counts[1 : nb + 1] + counts[2 : nb + 2]  # (nb, rows, w), centred on bin i
    best = window.argmax(axis=0).astype(small)  # (rows, w)
    return np.abs(b.astype(small) - best[None]) <= 1


def median_background(frames: Sequence[np.ndarray], valid: Valid | None = None) -> np.ndarray:
    """Per-pixel median of frames (same shape, uint8), computed strip by strip.

    ``valid``: optional masks, one per frame (non-zero where the frame,
    warped into the reference, shows the scene; None: everywhere): a pixel's
    median is over the frames that show it (over all where none does).
    """
    if not frames:
        raise ValueError("median_background: expected at least one frame")
    stack = np.stack(frames, axis=0)
    out = np.empty(stack.shape[1:], dtype=np.uint8)
    for r in range(0, stack.shape[1], _STRIP_ROWS):
        rows = slice(r, r + _STRIP_ROWS)
        part = stack[:, rows]
        ok = _covered(valid, len(frames), rows, part.shape[1:3])
        if ok is None or ok.all():
            out[rows] = np.median(part, axis=0).astype(np.uint8)
        else:
            masked = np.where(ok[..., None] if part.ndim == 4 else ok, part.astype(np.float32), np.nan)
            out[rows] = np.nanmedian(masked, axis=0).astype(np.uint8)
    return out


def modal_background(frames: Sequence[np.ndarray], bin_width: int = 8, valid: Valid | None = None) -> np.ndarray:
    """Per-pixel most frequent colour of frames (uint8 BGR), strip by strip.

    The grey level of each sample is binned (``bin_width`` levels); the bin
    with the most samples, counted with its two neighbours, wins. Among the
    samples in those three bins the same is done for red against blue, and
    then among those left for green against both (``_CHROMA_BINS`` bins
    each), so that a vehicle as bright as the road but of another colour
    does not tint it; the background is the mean colour of the samples
    left. Unlike
    the median this holds the road even where vehicles cover a pixel for
    more than half the samples, as long as they are different vehicles
    (queues that move up); only one vehicle standing still longer than the
    road shows there wins.

    ``valid``: optional masks, one per frame (non-zero where the frame,
    warped into the reference, shows the scene; None: everywhere). Only the
    frames that show a pixel count there (all, where none does): at the
    edge of the reference frame, a drifting camera's warped frames hold
    the nearest edge pixel repeated, not the scene.
    """
    if not frames:
        raise ValueError("modal_background: expected at least one frame")
    h, w = frames[0].shape[:2]
    nb = 256 // bin_width
    # Counts of three bins stay below 3 * len(frames): 16 bits hold them for up to 10,922 samples.
    small = np.int16 if 3 * len(frames) <= np.iinfo(np.int16).max else np.int32
    out = np.empty((h, w, 3), np.uint8)
    for r in range(0, h, _STRIP_ROWS):
        raw = np.stack([f[r : r + _STRIP_ROWS] for f in frames])  # (N, rows, w, 3)
        strip = raw.astype(np.float32)
        grey = strip @ np.array([0.114, 0.587, 0.299], np.float32)
        b = np.minimum((grey / bin_width).astype(np.int32), nb - 1)  # (N, rows, w)
        ok = _covered(valid, len(frames), slice(r, r + _STRIP_ROWS), b.shape[1:])
        if ok is not None:
            b[~ok] = nb + 1  # counted in a bin of their own, beyond the window, and never near the mode
        near = _modal_window(b, nb, small)
        # Then the most frequent colour among those samples: a vehicle of the
        # road's grey but of another colour (an orange truck) falls in its grey
        # bins, and would tint the mean. Red against blue, then green against both.
        blue, green, red = (raw[..., k].astype(np.int16) for k in range(3))
        red_blue = (red - blue + 256) >> 5  # bins of 32 from 1 to 511: 0 to 15
        green_rb = (2 * green - red - blue + 512) >> 6  # bins of 64 from 2 to 1022: 0 to 15
        for c in (red_blue, green_rb):
            c[~near] = _CHROMA_BINS + 1
            near = _modal_window(c, _CHROMA_BINS, small)
        # Sum of the colours in the winning bins, frame after frame (as summing over the stack).
        num = np.zeros(strip.shape[1:], np.float32)
        for k, f in enumerate(frames):
            cv2.accumulate(f[r : r + _STRIP_ROWS], num, mask=near[k].view(np.uint8))
        den = np.maximum(near.sum(axis=0), 1)[..., None]
        out[r : r + _STRIP_ROWS] = np.clip(num / den + 0.5, 0, 255).astype(np.uint8)
    return out
