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
ends (:mod:`dtdata.detect.motion.split`). Every detection carries an oriented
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

from collections.abc import Callable
from typing import Any

import cv2
import numpy as np

from dtdata.detect.motion.blobs import Blobs
from dtdata.detect.motion.config import MotionConfig
from dtdata.detect.motion.foreground import _ROAD_MARGIN_PX, Foreground
from dtdata.detect.motion.hold import (
    _HOLD_SEARCH_PX,
    Holding,
    _Held,
)
from dtdata.detect.motion.split import (
    Footprint,
    Silhouettes,
    min_area_rect,
    pixel_range,
)
from dtdata.detect.motion.views import ObliqueView, TopDownView
from dtdata.types import Detections
from dtdata.vehicles import classify_size

# Longest length / width of a vehicle's blob (a 16 m truck is 6.4).
_MAX_ASPECT = 8.0


# Margin (full-resolution px) dropped inside the covered part of a warped frame: near its
# edge the warp interpolates with pixels from outside the frame.
_EDGE_MARGIN_PX = 15
# Least side (px) of the closing that fills small holes in the foreground after the opening.
_MIN_CLOSE_PX = 3
# A blob's mean difference from the background at this many times ``threshold`` gives full contrast (score 1).
_FULL_CONTRAST = 3.0
# Added to a blob's fill of its oriented box for the fill's share of the score: a blob filling at least
# 1 - this of its box (a vehicle's outline, corners cut) scores full.
_FILL_OFFSET = 0.3


ToGround = Callable[[np.ndarray], np.ndarray]




def _oriented(rect: tuple[tuple[float, float], tuple[float, float], float]) -> np.ndarray:
    """``cv2.minAreaRect`` output as ``cx, cy, length, width, angle`` (length >= width)."""
    (cx, cy), (w, h), ang = rect
    if h > w:
        w, h, ang = h, w, ang + 90.0
    ang = (ang + 90.0) % 180.0 - 90.0
    if ang <= -90.0:
        ang += 180.0
    return np.array([cx, cy, w, h, ang], np.float64)


class MotionDetector(Foreground, Blobs, Holding):
    """Finds vehicles as blobs that differ from a background in reference pixels.

    Args:
        background: Background image in reference pixels (BGR uint8).
        config: The detector's settings (:class:`~dtdata.detect.motion.config.MotionConfig`).
        roi_mask: Optional uint8 mask in reference pixels (non-zero = inside).
        to_ground: Optional mapping of (N, 2) reference pixels to (N, 2)
            ground metres; enables metric size filtering, splitting and classes.
        silhouettes: Optional camera model of vehicle silhouettes
            (:class:`dtdata.detect.motion.split.Silhouettes`, for oblique
            views): the detector then follows the oblique rules
            (:class:`~dtdata.detect.motion.views.ObliqueView`), else those of a
            view from above (:class:`~dtdata.detect.motion.views.TopDownView`).
        **settings: Settings that override ``config``'s (its field names).

    Example:
        >>> det = MotionDetector(background, MotionConfig(threshold=25), to_ground=cal.to_ground)  # doctest: +SKIP
    """

    def __init__(
        self,
        background: np.ndarray,
        config: MotionConfig | None = None,
        roi_mask: np.ndarray | None = None,
        *,
        to_ground: ToGround | None = None,
        silhouettes: Silhouettes | None = None,
        **settings: Any,
    ) -> None:
        cfg = (config or MotionConfig()).with_settings(**settings)
        self.config = cfg
        self.background = background.astype(np.float32)
        self._bg_u8 = np.ascontiguousarray(background, dtype=np.uint8)
        self._since_update = 0
        self.threshold = float(cfg.threshold)
        self.low_threshold = self.threshold if cfg.low_threshold is None else min(float(cfg.low_threshold), self.threshold)
        self.min_area_px = float(cfg.min_area_px)
        h, w = background.shape[:2]
        self.size = (w, h)
        self.max_area_px = cfg.max_area_fraction * h * w
        k = max(1, int(cfg.morph_kernel_px))
        self._open = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k))
        c = max(_MIN_CLOSE_PX, k)
        self._close = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (c, c))
        self.roi_mask = roi_mask
        self.to_ground = to_ground
        self.min_area_m2 = float(cfg.min_area_m2)
        self.max_vehicle_width_m = float(cfg.max_vehicle_width_m)
        self.max_car_length_m = float(cfg.max_car_length_m)
        self.alpha = 0.0 if cfg.update_seconds <= 0 else min(1.0, 1.0 / (cfg.update_seconds * cfg.fps))
        self.shadow_ratio = cfg.shadow_ratio
        self.hold_frames = int(cfg.hold_frames)
        self.hold_ncc = float(cfg.hold_ncc)
        # Pixel constants, stated at full resolution, in pixels of the pictures given.
        self._edge_kernel = cfg.kernel(_EDGE_MARGIN_PX)
        self._road_kernel = cfg.kernel(_ROAD_MARGIN_PX)
        self._search_px = cfg.px_int(_HOLD_SEARCH_PX)
        self._held: list[_Held] = []
        # The oblique parts that _split_seen could not divide, by id (holding them keeps their ids unique).
        self._unresolved: dict[int, np.ndarray] = {}
        self._frame: np.ndarray | None = None
        self._mask: np.ndarray | None = None
        self._edge: np.ndarray | None = None
        self.colour_cut = cfg.colour_cut
        self.silhouettes = silhouettes
        self.view: TopDownView = TopDownView(cfg.colour_cut) if silhouettes is None else ObliqueView(silhouettes)
        self.gain = np.ones(3, np.float32)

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
            valid = cv2.erode(valid, self._edge_kernel)
        mask, diff = self._foreground(frame_ref, valid)
        grey = cv2.cvtColor(frame_ref, cv2.COLOR_BGR2GRAY)
        self._frame = frame_ref
        self._mask = mask
        self._edge = self.view.picture_end(self, mask, valid)
        # boxes: each blob's whole-pixel box [x1, x2) x [y1, y2) (patches, matching held
        # vehicles); edges: the box returned, in pixel coordinates with centres at integers.
        boxes, obbs, scores, labels, edges, blob_ids, kept = [], [], [], [], [], [], []
        inside, mask_left = self.view.hold_inside(self, grey, mask)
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
            contrast = float(diff[seen[:, 1], seen[:, 0]].mean()) / (_FULL_CONTRAST * self.threshold) if len(seen) else 0.0
            fill = len(pts) / max(obb[2] * obb[3], 1.0)
            label = "unknown"
            if self.to_ground is not None:
                mpp = self._metres_per_px(obb[0], obb[1])
                label = classify_size(obb[2] * mpp, obb[3] * mpp)
            boxes.append([x1, y1, x2, y2])
            edges.append(self.view.box_edges(pts, diff, (x1, y1, x2, y2)))
            obbs.append(obb)
            scores.append(float(np.clip(min(contrast, 1.0) * min(1.0, _FILL_OFFSET + fill), 0.0, 1.0)))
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
            blob=self.view.blob_ids(blob_ids),
        )
