"""The built-in weight-free detector: a background model plus blobs.

The background lives in reference pixels (frames are stabilised first), so
camera drift does not smear it. It starts as the per-pixel median of frames
sampled across the whole flight (a long horizon: a vehicle that stops for
less than half the flight is not part of it) and is then updated slowly,
only where a frame shows road, so a slow change of light is followed while
stopped vehicles never melt into it. Each frame is corrected for a global
change of brightness (clouds, auto exposure) before it is compared, and
pixels that are a darker copy of the background with the same colour
(shadows) are not counted as foreground.

Connected blobs of foreground become vehicles. With a ground mapping
(``to_ground``, reference pixels -> metres, from the calibration) each blob
gets its size in metres: blobs too wide or too long for one vehicle are
split where the foreground is thinnest, too small ones are dropped, and the
class follows from length and width. In oblique views (``silhouettes``) the
sizes are those of the blob's footprint, without the height of the roof and
sides, and vehicles side by side are cut where the near one's silhouette
ends (:mod:`dtdata.detect.split`). Every detection carries an oriented
box (``cv2.minAreaRect``) and a confidence from its contrast and fill.

A vehicle whose blob vanishes while it still looks as it did when last seen
(normalised cross-correlation of its patch) is kept as a held detection, so
a vehicle that has stopped long enough to blend into the background is
still reported until it drives off.

Example:
    >>> det = MotionDetector(background, to_ground=cal.to_ground)  # doctest: +SKIP
    >>> d = det.detect(reference_aligned_frame, index=12)  # doctest: +SKIP
    >>> d.labels  # doctest: +SKIP
    array(['car', 'car', 'truck'], dtype=object)
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from dtdata.detect.split import (
    Footprint,
    Silhouettes,
    blob_raster,
    fill_holes,
    min_area_rect,
    nonzero_pixels,
    pixel_range,
)
from dtdata.geometry.calibrate import metres_per_px
from dtdata.geometry.ground import VEHICLE_DIMS_M
from dtdata.types import Detections

__all__ = ["MotionDetector", "median_background", "modal_background", "classify_metric_size"]

# Rows per strip when taking the median, to bound memory on 4K frames.
_STRIP_ROWS = 64
# Bins of each colour difference in the modal background: red - blue in bins of
# 32 levels and 2 green - red - blue in bins of 64 (the shifts in modal_background).
_CHROMA_BINS = 16
# Longest length / width of a vehicle's blob (a 16 m truck is 6.4).
_MAX_ASPECT = 8.0
# Extra margin dropped inside the covered part of a warped frame.
_EDGE_KERNEL = np.ones((15, 15), np.uint8)
# The background is updated on every n-th frame (with n times the rate).
_UPDATE_EVERY = 5
# Least correlation of the frame's local texture with the background's where a pixel is taken for shadow.
_SHADOW_NCC = 0.5
# The window (half-resolution pixels) over which texture is compared, and around a sure shadow pixel.
_SHADOW_WINDOW = np.ones((5, 5), np.uint8)
# Every n-th pixel (both axes) is used to estimate the global gain.
_GAIN_STRIDE = 8
# A vehicle at rest is taken out of its blob when the blob has at least this many times its pixels.
_HOLD_INSIDE_AREA = 1.3
# The most of a vehicle's pixels (inside its blurred edge, which the kernel strips) that
# may have turned to road while it is held inside a larger blob.
_HOLD_LOST = 0.05
# The least share of a car's silhouette that a vehicle held inside a larger blob covers.
_WHOLE_SHARE = 0.5
# How far (px) a vehicle held inside a larger blob is followed from one frame to the next.
_HOLD_SEARCH_PX = 3
# A moving vehicle seen alone is followed into a larger blob when its box overlaps its
# box of the frame before by at least this IoU, and neither side changed by more than
# this many pixels.
_FOLLOW_IOU = 0.3
_FOLLOW_RESIZE_PX = 2
# Strips a vehicle's blurred edge before counting how much of it turned to road.
_HOLD_CORE_KERNEL = np.ones((3, 3), np.uint8)
# The margin around a vehicle at rest taken out of its blob with it (its blurred edge).
_HOLD_CUT_KERNEL = np.ones((3, 3), np.uint8)
# Every grey level in each of three channels: the table of a per-channel product.
_RAMP3 = np.repeat(np.arange(256, dtype=np.uint8)[None, :, None], 3, axis=2)
# Pieces at most this far apart (m) in a top-down view are joined without
# evidence between them: a band of a roof as grey as the road, not the gap
# between two queued vehicles (a metre or more).
_TOUCH_M = 0.4
# Shortest footprint (m) that is split as vehicles side by side in an oblique view: half a
# car. A shorter piece (a truck's cab set off by a row of road-coloured pixels) is left
# whole for the joining of pieces.
_MIN_SIDE_BY_SIDE_M = 2.25
# How much wider (m) than one vehicle the footprint of a vehicle taller than its class may come out.
_TALLER_M = 1.0

ToGround = Callable[[np.ndarray], np.ndarray]


Valid = Sequence[np.ndarray | None]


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


def classify_metric_size(length_m: float, width_m: float) -> str:
    """Vehicle class from its footprint in metres.

    Motorcycle: shorter than 3 m and narrower than 1.3 m; car: up to 5.4 m;
    van: up to 7.5 m; bus: 10.5 to 13.5 m long and at least 2.3 m wide;
    truck: any other longer vehicle. ``unknown`` without a finite size.

    Example:
        >>> classify_metric_size(4.5, 1.8), classify_metric_size(12.0, 2.5)
        ('car', 'bus')
    """
    if not (np.isfinite(length_m) and np.isfinite(width_m)):
        return "unknown"
    if length_m < 3.0 and width_m < 1.3:
        return "motorcycle"
    if length_m < 5.4:
        return "car"
    if length_m < 7.5:
        return "van"
    if 10.5 <= length_m <= 13.5 and width_m >= 2.3:
        return "bus"
    return "truck"


@dataclass
class _Held:
    """A vehicle remembered from an earlier frame."""

    box: np.ndarray  # x1, y1, x2, y2 (int): the blob's pixels are [x1, x2) x [y1, y2)
    edges: np.ndarray  # the box as detected (float, pixel centres at integers)
    template: np.ndarray  # grey patch when last seen as foreground
    oriented: np.ndarray
    label: str
    score: float
    still: bool = False  # nearly the same box as in the frame before
    held_frames: int = 0
    pixels: np.ndarray | None = None  # bool, the box's pixels that were the vehicle's blob
    whole: bool | None = None  # whether those pixels make a whole vehicle (found when first needed)
    several: bool = False  # a blob too large for one vehicle that no cut divided
    rest: bool = False  # still, and no edge of its box moved by more than a pixel
    # Oblique views: how far its box moved since the frame before (px, x and y), for a
    # moving vehicle seen alone in its blob (or followed inside a larger one); None otherwise.
    velocity: np.ndarray | None = None


class MotionDetector:
    """Finds vehicles as blobs that differ from a background in reference pixels.

    Args:
        background: Background image in reference pixels (BGR uint8).
        threshold: Grey-level difference (0-255) that counts as foreground.
        min_area_px: Smallest blob area kept, in pixels.
        max_area_fraction: Largest blob area kept, as a fraction of the frame.
        morph_kernel_px: Size of the opening that removes speckle noise.
        roi_mask: Optional uint8 mask in reference pixels (non-zero = inside).
        to_ground: Optional mapping of (N, 2) reference pixels to (N, 2)
            ground metres; enables metric size filtering, splitting and classes.
        min_area_m2: Smallest blob footprint kept, m² (with ``to_ground``).
        max_vehicle_width_m: Blobs wider than this (m) are split across.
        max_car_length_m: Narrow blobs (under 2.2 m wide, so not a truck or
            bus) longer than this (m) are split along.
        update_seconds: Time constant (s) of the background update on road
            pixels; 0 turns the update off.
        fps: Frame rate, for ``update_seconds``.
        shadow_ratio: ``(low, high)`` brightness ratio to the background in
            which a pixel of unchanged colour is taken for shadow; ``None``
            turns shadow suppression off.
        hold_frames: Frames a vehicle that no longer differs from the
            background is held while its patch is unchanged; 0 turns it off.
        hold_ncc: Normalised cross-correlation (0-1) above which a held
            patch counts as unchanged.
        low_threshold: Weaker grey-level difference that still counts as
            foreground where it is connected to a pixel above ``threshold``
            (hysteresis), so vehicles of nearly the road's colour stay whole;
            ``None`` uses ``threshold`` alone.
        colour_cut: Split a too-long or too-wide blob with no thin place at
            the sharpest change of colour (vehicles touching nose to tail or
            side by side). Right for top-down views; off for oblique ones,
            where a vehicle's roof and sides differ in colour.
        silhouettes: Optional camera model of vehicle silhouettes
            (:class:`dtdata.detect.split.Silhouettes`, for oblique views):
            blobs are then sized by their footprint, without the height that
            the roof and sides add in the picture, and blobs of vehicles side
            by side are cut where the near vehicle's silhouette ends.
    """

    def __init__(
        self,
        background: np.ndarray,
        threshold: float = 30.0,
        min_area_px: float = 60.0,
        max_area_fraction: float = 0.05,
        morph_kernel_px: int = 3,
        roi_mask: np.ndarray | None = None,
        *,
        to_ground: ToGround | None = None,
        min_area_m2: float = 1.0,
        max_vehicle_width_m: float = 3.0,
        max_car_length_m: float = 6.5,
        update_seconds: float = 60.0,
        fps: float = 30.0,
        shadow_ratio: tuple[float, float] | None = (0.45, 0.9),
        hold_frames: int = 900,
        hold_ncc: float = 0.8,
        low_threshold: float | None = 12.0,
        colour_cut: bool = True,
        silhouettes: Silhouettes | None = None,
    ) -> None:
        self.background = background.astype(np.float32)
        self._bg_u8 = np.ascontiguousarray(background, dtype=np.uint8)
        self._since_update = 0
        self.threshold = float(threshold)
        self.low_threshold = self.threshold if low_threshold is None else min(float(low_threshold), self.threshold)
        self.min_area_px = float(min_area_px)
        h, w = background.shape[:2]
        self.size = (w, h)
        self.max_area_px = max_area_fraction * h * w
        k = max(1, int(morph_kernel_px))
        self._open = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k))
        c = max(3, k)
        self._close = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (c, c))
        self.roi_mask = roi_mask
        self.to_ground = to_ground
        self.min_area_m2 = float(min_area_m2)
        self.max_vehicle_width_m = float(max_vehicle_width_m)
        self.max_car_length_m = float(max_car_length_m)
        self.alpha = 0.0 if update_seconds <= 0 else min(1.0, 1.0 / (update_seconds * fps))
        self.shadow_ratio = shadow_ratio
        self.hold_frames = int(hold_frames)
        self.hold_ncc = float(hold_ncc)
        self._held: list[_Held] = []
        # The oblique parts that _split_seen could not divide, by id (holding them keeps their ids unique).
        self._unresolved: dict[int, np.ndarray] = {}
        self._frame: np.ndarray | None = None
        self._mask: np.ndarray | None = None
        self._edge: np.ndarray | None = None
        self.colour_cut = colour_cut
        self.silhouettes = silhouettes
        self.gain = np.ones(3, np.float32)

    # -- foreground ---------------------------------------------------------------

    def _gain(self, frame: np.ndarray, valid: np.ndarray | None) -> np.ndarray:
        """Per-channel brightness ratio frame / background over likely-road pixels."""
        s = _GAIN_STRIDE
        f = frame[::s, ::s].reshape(-1, 3).astype(np.float32)
        b = self.background[::s, ::s].reshape(-1, 3)
        ok = (_channel_min(b) > 8) & (_channel_min(f) > 8)
        if valid is not None:
            ok &= valid[::s, ::s].reshape(-1) > 0
        if ok.sum() < 100:
            return np.ones(3, np.float32)
        r = f[ok] / b[ok]
        # Most pixels are road; the median ratio ignores vehicles and shadows.
        return np.median(np.ascontiguousarray(r.T), axis=1).astype(np.float32)

    def foreground(self, frame_ref: np.ndarray, valid: np.ndarray | None = None) -> np.ndarray:
        """Binary foreground mask (uint8 0/255) of a reference-aligned frame."""
        return self._foreground(frame_ref, valid)[0]

    def _foreground(
        self, frame_ref: np.ndarray, valid: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray]:
        self.gain = self._gain(frame_ref, valid)
        g = self.gain
        if np.all(np.abs(g - 1.0) < 0.01):
            bg = self._bg_u8
        else:
            # The same saturated products as multiplying every pixel, through a table per channel.
            bg = cv2.LUT(self._bg_u8, cv2.multiply(_RAMP3, (float(g[0]), float(g[1]), float(g[2]), 0.0)))
        c0, c1, c2 = cv2.split(cv2.absdiff(frame_ref, bg))
        diff = cv2.max(cv2.max(c0, c1), c2)  # uint8, grey levels
        m = (diff > self.low_threshold).view(np.uint8)
        if self.shadow_ratio is not None:
            ys, xs = nonzero_pixels(m)
            if len(ys):
                lo, hi = self.shadow_ratio
                fp, bp = frame_ref[ys, xs].astype(np.float32), bg[ys, xs].astype(np.float32)
                fs = fp[:, 0] + fp[:, 1] + fp[:, 2]
                bs = bp[:, 0] + bp[:, 1] + bp[:, 2] + 1e-3
                ratio = fs / bs
                # Colour direction unchanged: chromaticities agree within a few percent.
                chroma = _channel_max(np.abs(fp / (fs[:, None] + 1e-3) - bp / bs[:, None]))
                cand = (ratio >= lo) & (ratio <= hi) & (chroma < 0.03)
                if cand.any():
                    # A shadow keeps the road's texture, darkened; paint replaces it.
                    # Texture is measured at half resolution, which is plenty for it.
                    yc, xc = ys[cand], xs[cand]
                    sf, sb, ncc = _texture(
                        cv2.pyrDown(cv2.cvtColor(frame_ref, cv2.COLOR_BGR2GRAY)),
                        cv2.pyrDown(cv2.cvtColor(bg, cv2.COLOR_BGR2GRAY)),
                        5,
                        correlate=self.silhouettes is not None,
                    )
                    yh = np.minimum(yc // 2, sf.shape[0] - 1)
                    xh = np.minimum(xc // 2, sf.shape[1] - 1)
                    tex = sb[yh, xh]
                    # Its strength, darkened; seen obliquely also its pattern
                    # (the frame's texture follows the road's there), as the
                    # flat, darker side of a grey vehicle next to the edge of
                    # its roof varies as much as the road does. Where a window
                    # straddles the shadow's own edge the pattern is lost, so
                    # pixels that keep the strength within a window of ones
                    # that keep both count too.
                    kept = (tex > 3.0) & (sf[yh, xh] >= 0.8 * ratio[cand] * tex)
                    if ncc is not None:
                        sure = np.zeros(sf.shape, np.uint8)
                        sure[yh[kept], xh[kept]] = ncc[yh[kept], xh[kept]] >= _SHADOW_NCC
                        kept &= cv2.dilate(sure, _SHADOW_WINDOW)[yh, xh] > 0
                    m[yc[kept], xc[kept]] = 0
        m = m * np.uint8(255)
        if valid is not None:
            m &= valid
        if self.roi_mask is not None:
            m &= self.roi_mask
        m = cv2.morphologyEx(m, cv2.MORPH_OPEN, self._open)
        if self.low_threshold < self.threshold:
            # Hysteresis: keep weak regions only where they hold a strong pixel.
            n, labels = cv2.connectedComponents(m, connectivity=8)
            strong = labels[(diff > self.threshold) & (m > 0)]
            lut = np.zeros(n, np.uint8)
            lut[np.bincount(strong, minlength=n) > 0] = 255
            lut[0] = 0
            if n <= 256:
                m = cv2.LUT(labels.astype(np.uint8), np.pad(lut, (0, 256 - n)))
            else:
                m = np.take(lut, labels)
        m = cv2.morphologyEx(m, cv2.MORPH_CLOSE, self._close)
        return m, diff

    def _update_background(self, frame_ref: np.ndarray, fg: np.ndarray, valid: np.ndarray | None) -> None:
        if self.alpha <= 0:
            return
        self._since_update += 1
        if self._since_update < _UPDATE_EVERY:
            return
        self._since_update = 0
        road = cv2.bitwise_not(cv2.dilate(fg, np.ones((7, 7), np.uint8)))
        for h in self._held:
            x1, y1, x2, y2 = h.box
            road[y1:y2, x1:x2] = 0
        if valid is not None:
            road &= valid
        # Follow the light in the background's own brightness (undo the gain).
        g = np.maximum(self.gain, 1e-3)
        target = frame_ref.astype(np.float32)
        if not np.all(np.abs(g - 1.0) < 0.01):
            target = cv2.multiply(target, tuple(float(1.0 / x) for x in g) + (0.0,))
        cv2.accumulateWeighted(target, self.background, min(1.0, self.alpha * _UPDATE_EVERY), mask=road)
        self._bg_u8 = cv2.convertScaleAbs(self.background)

    # -- blobs ---------------------------------------------------------------------

    def _metres_per_px(self, x: float, y: float) -> float:
        assert self.to_ground is not None
        return float(metres_per_px(self.to_ground, np.array([[x, y]]))[0])

    def _blobs(self, mask: np.ndarray, diff: np.ndarray | None = None) -> tuple[list[np.ndarray], list[int]]:
        """Pixel coordinates (K, 2) of each kept blob, after splitting merged ones, and its blob id.

        Parts cut apart from one connected blob share its id; others have -1.
        """
        self._unresolved = {}
        n, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
        out: list[np.ndarray] = []
        comp: list[int] = []
        blobs: list[tuple[int, np.ndarray]] = []
        for k in range(1, n):
            area = stats[k, cv2.CC_STAT_AREA]
            if area < self.min_area_px or area > self.max_area_px:
                continue
            x, y = stats[k, cv2.CC_STAT_LEFT], stats[k, cv2.CC_STAT_TOP]
            w, h = stats[k, cv2.CC_STAT_WIDTH], stats[k, cv2.CC_STAT_HEIGHT]
            ys, xs = nonzero_pixels(labels[y : y + h, x : x + w] == k)
            blobs.append((k, np.stack([xs + x, ys + y], axis=1)))
        footprints: list[Footprint | None] = [None] * len(blobs)
        if self.silhouettes is not None and self.to_ground is not None:
            # Headings of the single vehicles first: they set the heading of
            # blobs whose own shape does not tell it (two cars side by side).
            for b, (_, pts) in enumerate(blobs):
                footprints[b] = fp = self.silhouettes.footprint(pts)[0]
                whole = 1.2 <= fp.width_m <= self.max_vehicle_width_m and 3.0 <= fp.length_m <= self.max_car_length_m
                if fp.elongated and whole:
                    self.silhouettes.note_heading(fp.heading)
        merging = self.to_ground is not None and diff is not None
        for (k, pts), fp in zip(blobs, footprints, strict=True):
            if self.to_ground is None:
                parts = [pts]
            elif merging and self._too_small(pts):
                # Too small for a vehicle, but maybe a piece of one: kept for the joining.
                parts = [pts]
            elif self._edge is not None and self._edge[pts[:, 1], pts[:, 0]].any():
                # Seen from above, a blob cut by the end of the picture is mostly one
                # cut vehicle (vehicles rarely touch in the picture): its size says
                # nothing about how many it holds, and it is not split into pieces.
                # (Seen obliquely, such a blob often holds a neighbour too.)
                parts = [pts]
            elif self.silhouettes is not None:
                parts = self._split_seen(pts, self.silhouettes, 0, fp)
            else:
                parts = self._split(pts)
            out.extend(parts)
            comp.extend([k] * len(parts))
        if merging:
            if len(out) > 1:
                out, comp = self._merge_fragments(out, comp, diff)
            kept = [k for k, p in enumerate(out) if not self._too_small(p)]
            out, comp = [out[k] for k in kept], [comp[k] for k in kept]
        pieces = Counter(comp)
        return out, [k if pieces[k] > 1 else -1 for k in comp]

    def _too_small(self, pts: np.ndarray) -> bool:
        """Fewer pixels than ``min_area_m2`` covers at the blob's place."""
        c = sum(pixel_range(pts)) / 2.0
        mpp = self._metres_per_px(float(c[0]), float(c[1]))
        return len(pts) * mpp * mpp < self.min_area_m2

    def _merge_fragments(
        self, blobs: list[np.ndarray], comp: list[int], diff: np.ndarray
    ) -> tuple[list[np.ndarray], list[int]]:
        """Join pieces of one vehicle whose roof is close to the road's colour.

        Two blobs are joined when they lie within 1 m of each other, their
        union is no wider than one vehicle and no longer than 18 m, and the
        pixels between them still differ from the background by 3/4 of
        ``low_threshold`` on average (road between two queued cars does
        not). In top-down views blobs no more than ``_TOUCH_M`` apart need no
        such evidence, and may be up to 1 m wider than ``max_vehicle_width_m``
        together. Blobs too small for a vehicle take part too, and are
        dropped when still too small after the joining.
        With ``colour_cut`` or ``silhouettes``, parts that were split from one
        blob are not joined again. Returns the blobs and, per blob, the
        component of its largest piece.
        """
        boxes = np.array([[*lo, *(hi + 1)] for lo, hi in map(pixel_range, blobs)], np.float64)
        parent = list(range(len(blobs)))

        def find(i: int) -> int:
            while parent[i] != i:
                parent[i] = parent[parent[i]]
                i = parent[i]
            return i

        cx, cy = (boxes[:, 0] + boxes[:, 2]) / 2, (boxes[:, 1] + boxes[:, 3]) / 2
        for i in range(len(blobs)):
            mpp = self._metres_per_px(cx[i], cy[i])
            reach = 1.0 / mpp
            gx = np.maximum(boxes[:, 0] - boxes[i, 2], boxes[i, 0] - boxes[:, 2])
            gy = np.maximum(boxes[:, 1] - boxes[i, 3], boxes[i, 1] - boxes[:, 3])
            for j in np.flatnonzero((gx <= reach) & (gy <= reach)):
                cut_apart = (self.colour_cut or self.silhouettes is not None) and comp[i] == comp[j]
                if j <= i or find(i) == find(int(j)) or cut_apart:
                    continue
                a, b = find(i), find(int(j))
                union = np.concatenate([blobs[k] for k in range(len(blobs)) if find(k) in (a, b)])
                # Seen from above, a gap of less than half a metre is a
                # low-contrast band of one roof (queued vehicles stand a metre
                # or more apart): no evidence is needed across it, and the union may be
                # as wide as a truck seen with its side (as a blob may be before
                # a split). Seen obliquely, vehicles in neighbouring lanes touch
                # in the picture, so there touching is no sign of one vehicle.
                touching = self.silhouettes is None and max(gx[j], gy[j]) * mpp <= _TOUCH_M
                if self.silhouettes is not None:
                    # Seen obliquely: the pieces of one vehicle fit in its silhouette.
                    if not self.silhouettes.fits_one(union):
                        continue
                else:
                    (ux, uy), (rw, rh), _ = min_area_rect(union)
                    m = self._metres_per_px(ux, uy)
                    widest = self.max_vehicle_width_m + (1.0 if touching else 0.0)
                    if min(rw, rh) * m > widest or max(rw, rh) * m > 18.0:
                        continue
                if not touching and _gap_evidence(union, diff) < 0.75 * self.low_threshold:
                    continue
                parent[b] = a
        groups: dict[int, list[int]] = {}
        for k in range(len(blobs)):
            groups.setdefault(find(k), []).append(k)
        joined = [blobs[g[0]] if len(g) == 1 else np.concatenate([blobs[k] for k in g]) for g in groups.values()]
        return joined, [comp[max(g, key=lambda k: len(blobs[k]))] for g in groups.values()]

    def _split(self, pts: np.ndarray, depth: int = 0) -> list[np.ndarray]:
        """Split a blob that is too wide or too long for one vehicle (by its metric size).

        First at thin bridges (the blob falls apart when eroded by about a
        metre), then at the thinnest place of its profile across or along.
        """
        (cx, cy), (rw, rh), _ = min_area_rect(pts)
        mpp = self._metres_per_px(cx, cy)
        length_m, width_m = max(rw, rh) * mpp, min(rw, rh) * mpp
        if len(pts) * mpp * mpp < self.min_area_m2:
            return []
        too_wide = width_m > self.max_vehicle_width_m
        too_long = (width_m < 2.2 and length_m > self.max_car_length_m) or length_m > 18.0
        if depth >= 4 or not (too_wide or too_long):
            return [pts]
        parts = _split_bridges(pts, max(1, int(round(0.5 / mpp))), self.min_area_m2 / (mpp * mpp))
        if len(parts) >= 2 and too_wide != too_long:
            # Only too wide: the vehicles lie side by side, so the parts must
            # be a metre apart across the largest part's long axis (a truck's
            # cab joins its trailer by a thin place in line with it, and a
            # top-down truck often looks too wide by its side); only too
            # long: a metre apart along it.
            main = _long_axis(max(parts, key=len))
            axis = np.array([-main[1], main[0]]) if too_wide else main
            if np.ptp([p.mean(axis=0) @ axis for p in parts]) * mpp < 1.0:
                parts = [pts]
        if len(parts) < 2:
            along = _long_axis(pts)
            across = np.array([-along[1], along[0]])
            colour = self._frame if self.colour_cut else None
            if too_wide:
                # A colour cut across only for clearly two vehicles wide: a truck's
                # side, seen off-nadir, widens it and differs from its roof.
                wide = width_m > self.max_vehicle_width_m + 1.0
                parts = _cut(pts, across, 1.5 / mpp, colour if wide else None)
            if len(parts) < 2 and too_long:
                parts = _cut(pts, along, 2.5 / mpp, colour)
        if len(parts) < 2:
            return [pts]
        return [q for p in parts for q in self._split(p, depth + 1)]

    def _unresolved_part(self, pts: np.ndarray) -> list[np.ndarray]:
        """An oblique part too large for one vehicle that no cut divides: kept, and marked as such."""
        self._unresolved[id(pts)] = pts
        return [pts]

    def _split_seen(
        self, pts: np.ndarray, sil: Silhouettes, depth: int, fp: Footprint | None = None
    ) -> list[np.ndarray]:
        """:meth:`_split` by the blob's footprint, with the camera's silhouettes.

        The sizes are those of the footprint (the blob eroded by a vehicle's
        height in the picture); a blob too wide for one vehicle is cut where
        the near vehicle's silhouette ends, one too long at the thinnest
        place or sharpest colour change along the heading.
        """
        c = sum(pixel_range(pts)) / 2.0
        mpp = self._metres_per_px(float(c[0]), float(c[1]))
        if len(pts) * mpp * mpp < self.min_area_m2:
            return []
        if fp is None or not fp.elongated:
            fp = sil.footprint(pts)[0]
        too_wide = fp.width_m > self.max_vehicle_width_m and fp.length_m >= _MIN_SIDE_BY_SIDE_M
        if too_wide and fp.width_m <= self.max_vehicle_width_m + _TALLER_M:
            # A footprint comes out up to a metre too wide where the vehicle is
            # taller than its class (a 3.9 m truck eroded by 3.5 m): a blob that
            # fits in one silhouette as long as it is holds one vehicle. (Two
            # cars side by side come out wider.)
            too_wide = not sil.fits_one(pts)
        # Longer than a car: a truck or bus stands taller in the picture than a row of cars.
        too_long = fp.length_m > 18.0 or (
            fp.length_m > self.max_car_length_m and not too_wide and not sil.looks_tall(pts, fp)
        )
        if depth >= 4:
            return self._unresolved_part(pts) if too_wide or too_long else [pts]
        if not (too_wide or too_long):
            if fp.length_m <= self.max_car_length_m:
                return [pts]
            # A truck or bus: a car in the far lane may show beyond one of its ends.
            cut = sil.cut_side_by_side(pts, fp, self._frame, 1.0, beside_only=True, fg=self._mask)
            if cut is None:
                return [pts]
            near, far, hidden = cut
            return [near, np.concatenate([far, hidden])]
        parts = _split_bridges(pts, max(1, int(round(0.5 / mpp))), self.min_area_m2 / (mpp * mpp), fill=True)
        if len(parts) < 2 and too_wide:
            cut = sil.cut_side_by_side(pts, fp, self._frame, 1.0, fg=self._mask)
            if cut is not None:
                near, far, hidden = cut
                far_parts = self._split_seen(far, sil, depth + 1)
                if len(far_parts) == 1 and len(hidden):
                    # One vehicle behind the near one: its box reaches down behind it.
                    far_parts = [np.concatenate([far_parts[0], hidden])]
                elif len(hidden):
                    # Several behind it (two cars beyond a truck): each reaches down
                    # behind it within its own extent along the heading.
                    far_parts = [np.concatenate([p, sil.hidden_behind(p, near, fp)]) for p in far_parts]
                return self._split_seen(near, sil, depth + 1) + far_parts
        if len(parts) < 2 and too_long:
            t, _, _, px_per_m = sil.image_axes(fp)
            parts = _cut(pts, t, 2.5 * px_per_m, self._frame)
        if len(parts) < 2:
            return self._unresolved_part(pts)
        return [q for p in parts for q in self._split_seen(p, sil, depth + 1)]

    # -- detection -----------------------------------------------------------------

    def detect(
        self, frame_ref: np.ndarray, index: int, valid: np.ndarray | None = None
    ) -> Detections:
        """Detect vehicles in one reference-aligned frame.

        Args:
            frame_ref: The frame warped into reference pixels (BGR uint8).
            index: Its frame index.
            valid: Optional uint8 mask of pixels that the warped frame covers.

        Returns:
            Detections in reference pixels with oriented boxes, labels (from
            metric size; ``unknown`` without ``to_ground``) and scores in
            [0, 1] from contrast and fill.
        """
        if valid is not None:
            # Near the edge of what a warped frame covers the background is unreliable.
            valid = cv2.erode(valid, _EDGE_KERNEL)
        mask, diff = self._foreground(frame_ref, valid)
        grey = cv2.cvtColor(frame_ref, cv2.COLOR_BGR2GRAY)
        self._frame = frame_ref
        self._mask = mask
        self._edge = None
        if self.silhouettes is None and self.to_ground is not None:
            # Where the picture ends (its border, or the edge of what a warped
            # frame covers): top-down blobs that reach it are not split.
            edge = np.zeros(mask.shape, np.uint8)
            edge[:2], edge[-2:], edge[:, :2], edge[:, -2:] = 1, 1, 1, 1
            if valid is not None:
                edge |= cv2.dilate((valid == 0).view(np.uint8), np.ones((5, 5), np.uint8))
            self._edge = edge
        # boxes: each blob's whole-pixel box [x1, x2) x [y1, y2) (patches, matching held
        # vehicles); edges: the box returned, in pixel coordinates with centres at integers.
        boxes, obbs, scores, labels, edges, blob_ids, kept = [], [], [], [], [], [], []
        inside, mask_left = self._hold_inside(grey, mask) if self.silhouettes is not None else ([], mask)
        parts, parts_blob = self._blobs(mask_left, diff)
        # A part that is the whole of its blob and nothing but its pixels: a vehicle seen alone.
        alone = [b == -1 for b in parts_blob]
        if inside:
            feet: dict[int, tuple[np.ndarray, Footprint]] = {}
            reached = [self._behind_held(p, inside, feet) for p in parts]
            alone = [a and q is p for a, p, q in zip(alone, parts, reached, strict=True)]
            parts = reached
            # What is left at a moving vehicle followed into a larger blob, less than a
            # whole vehicle, is mostly a piece of it that its patch missed: remembered
            # (it may come to rest as a vehicle of its own) but not returned.
            moving = [h for h in inside if h.velocity is not None]
            pieces = [bool(self._touching(p, moving)) and not self._whole_vehicle(p) for p in parts]
        else:
            pieces = [False] * len(parts)
        seen_alone, shown = [], []
        for pts, blob_id, single, piece in zip(parts, parts_blob, alone, pieces, strict=True):
            lo, hi = pixel_range(pts)
            x1, y1 = lo
            x2, y2 = hi + 1
            rect = min_area_rect(pts)
            obb = _oriented(rect)
            if obb[2] > _MAX_ASPECT * max(obb[3], 1.0):
                continue  # a thin streak (misregistered road marking, border), not a vehicle
            # Over the pixels that differ from the background (a part may also hold
            # the road-coloured side of its vehicle).
            seen = pts[mask[pts[:, 1], pts[:, 0]] > 0]
            contrast = float(diff[seen[:, 1], seen[:, 0]].mean()) / (3.0 * self.threshold) if len(seen) else 0.0
            fill = len(pts) / max(obb[2] * obb[3], 1.0)
            label = "unknown"
            if self.to_ground is not None:
                mpp = self._metres_per_px(obb[0], obb[1])
                label = classify_metric_size(obb[2] * mpp, obb[3] * mpp)
            boxes.append([x1, y1, x2, y2])
            if self.silhouettes is not None:
                # Seen obliquely, the footprint fit reads each edge on its own.
                edges.append(_half_contrast_edges(pts, diff))
            else:
                # From above the sides lie evenly around the footprint: a blur margin hardly moves its centre.
                edges.append(np.array([x1 - 0.5, y1 - 0.5, x2 - 0.5, y2 - 0.5], np.float64))
            obbs.append(obb)
            scores.append(float(np.clip(min(contrast, 1.0) * min(1.0, 0.3 + fill), 0.0, 1.0)))
            labels.append(label)
            blob_ids.append(blob_id)
            kept.append(pts)
            seen_alone.append(single)
            shown.append(not piece)
        fresh = np.array(boxes, np.float64).reshape(-1, 4)
        held = inside + self._hold(grey, fresh, index, inside)
        for h in held:
            if h.whole is False:
                continue  # a piece taken out of a blob with its vehicle, not a vehicle
            edges.append(h.edges)
            obbs.append(h.oriented)
            scores.append(h.score)
            labels.append(h.label)
            blob_ids.append(-1)
            shown.append(True)
        self._remember(grey, fresh, kept, np.array(obbs).reshape(-1, 5), scores, labels, held, edges, seen_alone)
        self._update_background(frame_ref, mask, valid)
        if not all(shown):
            edges, obbs, scores, labels, blob_ids = (
                [v for v, k in zip(a, shown, strict=True) if k] for a in (edges, obbs, scores, labels, blob_ids)
            )
        if not edges:
            return Detections.empty(index, space="reference")
        return Detections(
            frame=index,
            boxes=np.array(edges, np.float64),
            scores=np.array(scores),
            space="reference",
            oriented=np.array(obbs, np.float64),
            labels=np.array(labels, dtype=object),
            # Seen obliquely, vehicles overlap in the picture: parts the silhouettes cut apart stay apart.
            blob=np.array(blob_ids, np.int64) if self.silhouettes is not None else None,
        )

    def _hold_inside(self, grey: np.ndarray, mask: np.ndarray) -> tuple[list[_Held], np.ndarray]:
        """Vehicles at rest inside a larger blob, followed as they creep; and the mask without them.

        For oblique views, where vehicles in a queue overlap in the picture.

        A vehicle that came to rest on its own keeps its pixels when others
        stop beside or behind it (a queue at a light): the blob they form
        together is then larger than the vehicle. Its remembered patch is
        matched within ``_HOLD_SEARCH_PX`` of where it was (over the
        vehicle's own pixels, so a queue creeping on is followed); where it
        still correlates with how it looked (``hold_ncc``) and nearly all of
        it still differs from the road, it is held there and its pixels are
        taken out of the mask, so that the rest of the blob is the newcomers
        alone. A blob no larger than the vehicle is left to the fresh
        detection, and a part that was too large for one vehicle when it came
        to rest (no cut divided it) is not taken out. A piece smaller than
        ``_WHOLE_SHARE`` of a car's silhouette (a sliver cut off a vehicle) is
        taken out in the same way but not returned as a vehicle (``whole``).

        A moving vehicle seen alone in the frame before (``velocity``) is
        followed in the same way into a larger blob (drawing level with a
        vehicle in the next lane): its patch is matched around where its
        last step takes it, and the step is measured again. Moving pieces
        smaller than ``_WHOLE_SHARE`` of a car are left to the fresh detection.
        """
        cands = [
            h
            for h in self._held
            if (h.rest or h.velocity is not None)
            and not h.several
            and h.pixels is not None
            and h.held_frames < self.hold_frames
        ]
        if not cands:
            return [], mask
        _, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
        h_img, w_img = grey.shape
        r = _HOLD_SEARCH_PX
        out: list[_Held] = []
        left = mask
        for h in cands:
            # A moving vehicle is looked for where its last step takes it.
            ahead = np.zeros(2, int) if h.velocity is None else np.round(h.velocity).astype(int)
            x1, y1, x2, y2 = (int(v) for v in h.box + np.tile(ahead, 2))
            if x1 < r or y1 < r or x2 + r > w_img or y2 + r > h_img:
                continue
            own = h.pixels
            if h.velocity is not None and (h.whole is False or not _in_larger_blob(labels, stats, own, x1, y1)):
                # Moving: only a whole vehicle, and only looked for when a larger blob
                # holds it (else the fresh detection sees it).
                continue
            own_u8 = own.view(np.uint8)
            err = cv2.matchTemplate(grey[y1 - r : y2 + r, x1 - r : x2 + r], h.template, cv2.TM_SQDIFF, mask=own_u8)
            _, _, (mx, my), _ = cv2.minMaxLoc(err)
            # A flat patch may match as well a pixel off: it stays where it was.
            dx, dy = (0, 0) if err[r, r] <= 1.01 * err[my, mx] + 1.0 else (mx - r, my - r)
            x1, y1, x2, y2 = x1 + dx, y1 + dy, x2 + dx, y2 + dy
            if not _in_larger_blob(labels, stats, own, x1, y1):
                continue
            if _ncc(grey[y1:y2, x1:x2][own], h.template[own]) < self.hold_ncc:
                continue
            # Inside its blurred edge all of it differs from the road; a vehicle
            # that moved on farther than the search turns to road at one end.
            core = cv2.erode(own_u8, _HOLD_CORE_KERNEL) > 0
            if np.count_nonzero(mask[y1:y2, x1:x2][core] == 0) > _HOLD_LOST * np.count_nonzero(core):
                continue
            if h.whole is None:
                ys, xs = nonzero_pixels(own)
                h.whole = self._whole_vehicle(np.stack([xs + x1, ys + y1], axis=1))
            if h.velocity is not None and not h.whole:
                continue  # a moving piece is left to the fresh detection (and skipped from now on)
            if left is mask:
                left = mask.copy()
            cut = cv2.dilate(own_u8, _HOLD_CUT_KERNEL) > 0
            left[y1:y2, x1:x2][cut] = 0
            dx, dy = dx + int(ahead[0]), dy + int(ahead[1])
            if h.velocity is not None:
                h.velocity = np.array([dx, dy], np.float64)
            if dx or dy:
                shift = np.array([dx, dy, dx, dy])
                h.box = h.box + shift
                h.edges = h.edges + shift
                h.oriented = h.oriented + np.array([dx, dy, 0.0, 0.0, 0.0])
            h.held_frames += 1
            h.score = 0.5 * h.score if h.held_frames == 1 else h.score
            out.append(h)
        return out, left

    def _behind_held(
        self, pts: np.ndarray, inside: Sequence[_Held], feet: dict[int, tuple[np.ndarray, Footprint]]
    ) -> np.ndarray:
        """A part with the pixels of vehicles held inside its blob that hide its lower side.

        Once a vehicle at rest is taken out of the mask, a far vehicle behind
        it (a car in the lane beyond a truck) is left as the band of it that
        shows above; its box reaches down behind the held vehicle as its
        silhouette does (:meth:`Silhouettes.hidden_behind`). ``feet`` keeps
        each held vehicle's pixels and footprint for the frame (by ``id``).
        """
        assert self.silhouettes is not None
        for h in self._touching(pts, inside):
            if id(h) not in feet:
                x1, y1 = (int(v) for v in h.box[:2])
                ys, xs = nonzero_pixels(h.pixels)
                own = np.stack([xs + x1, ys + y1], axis=1)
                feet[id(h)] = (own, self.silhouettes.footprint(own)[0])
            near, fp = feet[id(h)]
            extra = self.silhouettes.hidden_behind(pts, near, fp)
            if len(extra):
                pts = np.concatenate([pts, extra])
        return pts

    @staticmethod
    def _touching(pts: np.ndarray, inside: Sequence[_Held]) -> list[_Held]:
        """The vehicles held inside a blob whose boxes come within 2 px of a part's pixels' box."""
        lo, hi = pixel_range(pts)
        out = []
        for h in inside:
            x1, y1, x2, y2 = (int(v) for v in h.box)
            if not (x1 > hi[0] + 2 or x2 < lo[0] - 2 or y1 > hi[1] + 2 or y2 < lo[1] - 2):
                out.append(h)
        return out

    def _whole_vehicle(self, pts: np.ndarray) -> bool:
        """Whether an oblique blob covers at least ``_WHOLE_SHARE`` of a car's silhouette where it stands."""
        assert self.silhouettes is not None
        fp = self.silhouettes.footprint(pts)[0]
        return len(pts) >= _WHOLE_SHARE * self.silhouettes.silhouette_area(fp.centre, fp.heading, VEHICLE_DIMS_M["car"])

    def _hold(self, grey: np.ndarray, fresh: np.ndarray, index: int, inside: Sequence[_Held] = ()) -> list[_Held]:
        """Remembered vehicles with no fresh blob whose patch has not changed."""
        out = []
        done = {id(h) for h in inside}
        for h in self._held:
            if not h.still or h.held_frames >= self.hold_frames or id(h) in done:
                continue
            if len(fresh) and _iou(h.box.astype(np.float64), fresh).max() > 0.1:
                continue
            x1, y1, x2, y2 = h.box
            patch = grey[y1:y2, x1:x2]
            if patch.shape != h.template.shape or _ncc(patch, h.template) < self.hold_ncc:
                continue
            h.held_frames += 1
            h.score = 0.5 * h.score if h.held_frames == 1 else h.score
            out.append(h)
        return out

    def _remember(
        self,
        grey: np.ndarray,
        fresh: np.ndarray,
        blobs: list[np.ndarray],
        obbs: np.ndarray,
        scores: list[float],
        labels: list[str],
        held: list[_Held],
        edges: list[np.ndarray],
        alone: Sequence[bool],
    ) -> None:
        if self.hold_frames <= 0:
            return
        mem = list(held)
        old = np.array([h.box for h in self._held], np.float64).reshape(-1, 4)
        h_img, w_img = grey.shape
        for k, b in enumerate(fresh.astype(int)):
            x1, y1, x2, y2 = b
            # Only a vehicle whole in the picture is held later: one that has come to
            # rest, or (oblique views) one moving that its blob shows alone.
            inside = x1 > 2 and y1 > 2 and x2 < w_img - 2 and y2 < h_img - 2
            still = rest = False
            velocity = None
            if inside and len(old):
                overlap = _iou(b.astype(np.float64), old)
                j = int(np.argmax(overlap))
                still = bool(overlap[j] >= 0.85)
                # At rest: no edge moved by more than a pixel (a long truck at speed
                # overlaps its last box by more than 0.85 too).
                rest = still and float(np.abs(b - old[j]).max()) <= 1.0
                step = b - old[j]
                if (
                    self.silhouettes is not None
                    and alone[k]
                    and not rest
                    and overlap[j] >= _FOLLOW_IOU
                    and abs(int(step[2] - step[0])) <= _FOLLOW_RESIZE_PX
                    and abs(int(step[3] - step[1])) <= _FOLLOW_RESIZE_PX
                ):
                    # Moving, seen alone, and the same size as its box the frame before.
                    velocity = np.array([step[0] + step[2], step[1] + step[3]], np.float64) / 2.0
            own = None
            if (rest or velocity is not None) and self.silhouettes is not None:
                # Its own pixels, for holding it inside a larger blob later (oblique views).
                own = np.zeros((y2 - y1, x2 - x1), bool)
                own[blobs[k][:, 1] - y1, blobs[k][:, 0] - x1] = True
            patch = grey[y1:y2, x1:x2].copy()
            unresolved = id(blobs[k]) in self._unresolved
            mem.append(
                _Held(
                    b,
                    edges[k],
                    patch,
                    obbs[k],
                    labels[k],
                    scores[k],
                    still,
                    pixels=own,
                    several=unresolved,
                    rest=rest,
                    velocity=velocity,
                )
            )
        self._held = mem


def _in_larger_blob(labels: np.ndarray, stats: np.ndarray, own: np.ndarray, x: int, y: int) -> bool:
    """Whether a vehicle's pixels ``own`` placed at ``(x, y)`` lie in a blob larger than it.

    At least half of them must still be foreground (else the vehicle left,
    or the plain hold sees to it), and the blob most of them fall in must
    hold at least ``_HOLD_INSIDE_AREA`` times as many pixels.
    """
    lab = labels[y : y + own.shape[0], x : x + own.shape[1]][own]
    lab = lab[lab > 0]
    n_own = int(np.count_nonzero(own))
    if len(lab) < 0.5 * n_own:
        return False
    return bool(stats[int(np.bincount(lab).argmax()), cv2.CC_STAT_AREA] >= _HOLD_INSIDE_AREA * n_own)


def _channel_min(a: np.ndarray) -> np.ndarray:
    """Least of the three channels of (N, 3) samples (as ``a.min(axis=1)``, several times faster)."""
    return np.minimum(np.minimum(a[:, 0], a[:, 1]), a[:, 2])


def _channel_max(a: np.ndarray) -> np.ndarray:
    """Largest of the three channels of (N, 3) samples (as ``a.max(axis=1)``)."""
    return np.maximum(np.maximum(a[:, 0], a[:, 1]), a[:, 2])


def _texture(
    a: np.ndarray, b: np.ndarray, k: int, correlate: bool
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Local standard deviations of two grey images in k x k windows and, with ``correlate``, their correlation."""
    fa, fb = a.astype(np.float32), b.astype(np.float32)
    ma, mb = cv2.blur(fa, (k, k)), cv2.blur(fb, (k, k))
    sa = np.sqrt(np.maximum(cv2.blur(fa * fa, (k, k)) - ma * ma, 0.0))
    sb = np.sqrt(np.maximum(cv2.blur(fb * fb, (k, k)) - mb * mb, 0.0))
    if not correlate:
        return sa, sb, None
    cov = cv2.blur(fa * fb, (k, k)) - ma * mb
    return sa, sb, cov / (sa * sb + 1e-3)


def _oriented(rect: tuple[tuple[float, float], tuple[float, float], float]) -> np.ndarray:
    """``cv2.minAreaRect`` output as ``cx, cy, length, width, angle`` (length >= width)."""
    (cx, cy), (w, h), ang = rect
    if h > w:
        w, h, ang = h, w, ang + 90.0
    ang = (ang + 90.0) % 180.0 - 90.0
    if ang <= -90.0:
        ang += 180.0
    return np.array([cx, cy, w, h, ang], np.float64)


def _long_axis(pts: np.ndarray) -> np.ndarray:
    """Unit vector of a blob's long axis: the principal direction of its pixels."""
    evals, evecs = np.linalg.eigh(np.cov(pts.T.astype(np.float64)))
    return evecs[:, int(np.argmax(evals))]


def _gap_evidence(pts: np.ndarray, diff: np.ndarray) -> float:
    """Mean background difference over the pixels of the blob's convex hull that it lacks."""
    lo, hi = pixel_range(pts)
    x0, y0 = lo
    x1, y1 = hi + 1
    hull = cv2.convexHull((pts - (x0, y0)).astype(np.int32))
    m = np.zeros((y1 - y0, x1 - x0), np.uint8)
    cv2.fillConvexPoly(m, hull, 1)
    m[pts[:, 1] - y0, pts[:, 0] - x0] = 0
    gap = m.astype(bool)
    if not gap.any():
        return float("inf")
    return float(diff[y0:y1, x0:x1][gap].mean())


def _split_bridges(pts: np.ndarray, radius_px: int, min_core_px: float, fill: bool = False) -> list[np.ndarray]:
    """Parts of a blob joined only by bridges thinner than ``2 * radius_px``.

    The blob is eroded; when two or more cores of at least ``min_core_px``
    pixels remain, every pixel goes to its nearest core. With ``fill``,
    the blob's holes are filled first (a row of holes along the
    edge between a roof and its side is no bridge between two vehicles).
    """
    from scipy.spatial import cKDTree

    img, (x0, y0) = blob_raster(pts, radius_px + 1, radius_px + 1, 255)
    if fill:
        img = fill_holes(img, 255)
    k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius_px + 1, 2 * radius_px + 1))
    n, lab, stats, _ = cv2.connectedComponentsWithStats(cv2.erode(img, k), connectivity=8)
    cores = [i for i in range(1, n) if stats[i, cv2.CC_STAT_AREA] >= 0.3 * min_core_px]
    if len(cores) < 2:
        return [pts]
    cy, cx = nonzero_pixels(np.isin(lab, cores))
    owner = lab[cy, cx]
    _, nearest = cKDTree(np.stack([cx, cy], axis=1)).query(
        np.stack([pts[:, 0] - x0, pts[:, 1] - y0], axis=1)
    )
    who = owner[nearest]
    return [pts[who == c] for c in cores]


def _cut(
    pts: np.ndarray, direction: np.ndarray, min_part_px: float, frame: np.ndarray | None = None
) -> list[np.ndarray]:
    """Cut a blob across ``direction`` at the thinnest place of its profile.

    The cut is made where the profile dips below 60 % of the thinner of the
    two parts' peaks and both parts are at least ``min_part_px`` long; where
    there is no such dip (vehicles touching in the picture), at the sharpest
    change of mean colour along ``direction`` if it exceeds 25 grey levels.
    """
    s = pts @ direction
    lo = s.min()
    bins = np.floor(s - lo).astype(int)
    prof = np.bincount(bins).astype(np.float64)
    if len(prof) < 2 * min_part_px + 1:
        return [pts]
    prof = np.convolve(prof, np.ones(3) / 3.0, mode="same")
    a, b = int(np.ceil(min_part_px)), len(prof) - int(np.ceil(min_part_px))
    if b <= a:
        return [pts]
    i = a + int(np.argmin(prof[a:b]))
    peak = min(prof[:i].max(), prof[i + 1 :].max())
    if prof[i] <= 0.6 * peak:
        return [pts[bins < i], pts[bins >= i]]
    if frame is None:
        return [pts]
    colours = frame[pts[:, 1], pts[:, 0]].astype(np.float64)
    counts = np.maximum(np.bincount(bins, minlength=len(prof)), 1)[:, None]
    mean = np.stack([np.bincount(bins, colours[:, c], minlength=len(prof)) for c in range(3)], 1) / counts
    # Compare the colour two bins before and after each place (edges are blurred).
    jump = np.zeros(len(prof))
    jump[2:-2] = np.abs(mean[4:] - mean[:-4]).max(axis=1)
    i = a + int(np.argmax(jump[a:b]))
    if jump[i] < 25.0:
        return [pts]
    return [pts[bins < i], pts[bins >= i]]


def _iou(box: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    x1 = np.maximum(box[0], boxes[:, 0])
    y1 = np.maximum(box[1], boxes[:, 1])
    x2 = np.minimum(box[2], boxes[:, 2])
    y2 = np.minimum(box[3], boxes[:, 3])
    inter = np.clip(x2 - x1, 0, None) * np.clip(y2 - y1, 0, None)
    a = (box[2] - box[0]) * (box[3] - box[1])
    b = (boxes[:, 2] - boxes[:, 0]) * (boxes[:, 3] - boxes[:, 1])
    return inter / np.maximum(a + b - inter, 1e-9)


def _ncc(a: np.ndarray, b: np.ndarray) -> float:
    """Normalised cross-correlation; for two flat patches, 1 when their levels agree."""
    a = a.astype(np.float32)
    b = b.astype(np.float32)
    if a.std() < 2.0 and b.std() < 2.0:
        return 1.0 if abs(float(a.mean()) - float(b.mean())) < 10.0 else 0.0
    a, b = a - a.mean(), b - b.mean()
    d = float(np.sqrt((a * a).sum() * (b * b).sum()))
    return float((a * b).sum() / d) if d > 1e-6 else 0.0


def _half_contrast_edges(pts: np.ndarray, diff: np.ndarray, reach: int = 3) -> np.ndarray:
    """A blob's box with each edge where the difference falls to half the vehicle's contrast.

    The blob holds every pixel whose difference from the background passes
    the low threshold, which under the camera's blur reaches a pixel or two
    beyond the vehicle. Across each edge, on the pixel lines where the blob
    reaches farthest, the profile of ``diff`` is followed from outside the
    blob inward to where it first reaches half the largest difference within
    ``reach`` pixels inside (interpolated between pixel centres); the edge
    is the median over those lines. An edge whose outside is itself above
    half (a neighbour, the border) keeps the blob's outer pixel boundary.

    Returns ``x1, y1, x2, y2`` in pixel coordinates with pixel centres at
    integers.
    """
    h, w = diff.shape
    lo, hi = pixel_range(pts)
    out = np.array([lo[0] - 0.5, lo[1] - 0.5, hi[0] + 0.5, hi[1] + 0.5])
    k = np.arange(-2, reach + 1)
    for axis in (0, 1):
        along, line = pts[:, axis], pts[:, 1 - axis]
        n_lines = int(line.max() - line.min() + 1)
        for o, slot in ((-1, axis), (1, axis + 2)):
            ext = np.full(n_lines, np.iinfo(np.int64).max if o < 0 else np.iinfo(np.int64).min, np.int64)
            (np.minimum if o < 0 else np.maximum).at(ext, line - line.min(), along)
            lines = np.flatnonzero(np.abs(ext) < np.iinfo(np.int64).max)
            e = ext[lines]
            far = e.min() if o < 0 else e.max()
            keep = np.abs(e - far) <= 1
            lines, e = lines[keep] + line.min(), e[keep]
            pos = e[:, None] - o * k[None, :]  # outside (k < 0) to inside
            size = w if axis == 0 else h
            if pos.min() < 0 or pos.max() >= size:
                continue
            v = (diff[lines[:, None], pos] if axis == 0 else diff[pos, lines[:, None]]).astype(np.float64)
            half = 0.5 * v[:, 2:].max(axis=1)
            above = v >= half[:, None]
            ok = ~above[:, 0]
            j = np.argmax(above, axis=1)
            ok &= j > 0
            if not ok.any():
                continue
            j, v, half, e = j[ok], v[ok], half[ok], e[ok]
            r = np.arange(len(j))
            a, b = v[r, j - 1], v[r, j]
            frac = np.where(b > a, (half - a) / np.maximum(b - a, 1e-9), 0.0)
            cross = k[j - 1] + frac
            out[slot] = float(np.median(e - o * cross))
    return out
