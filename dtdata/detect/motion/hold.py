"""Holding vehicles the foreground no longer shows whole.

A vehicle whose blob vanishes while its patch still looks as it did (NCC over
``hold_ncc``) is held: it has stopped and blended into the background. In
oblique views a vehicle at rest inside a queue's blob, and a moving vehicle
seen alone the frame before, are followed inside the larger blob and taken
out of it, so the rest is cut as the newcomers alone.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from dtdata.boxes import iou_matrix
from dtdata.detect.motion.split import (
    Footprint,
    nonzero_pixels,
    pixel_range,
)
from dtdata.vehicles import VEHICLE_DIMS_M

# A vehicle at rest is taken out of its blob when the blob has at least this many times its pixels.
_HOLD_INSIDE_AREA = 1.3


# The most of a vehicle's pixels (inside its blurred edge, which the kernel strips) that
# may have turned to road while it is held inside a larger blob.
_HOLD_LOST = 0.05
# Least share of a vehicle's pixels that must still be foreground where it is followed inside a larger
# blob: with less, it left (or the plain hold sees to it).
_HOLD_STILL_SHOWN = 0.5


# The least share of a car's silhouette that a vehicle held inside a larger blob covers.
_WHOLE_SHARE = 0.5


# How far (full-resolution px) a vehicle held inside a larger blob is followed from one frame to the next.
_HOLD_SEARCH_PX = 3


# A moving vehicle seen alone is followed into a larger blob when its box overlaps its
# box of the frame before by at least this IoU ...
_FOLLOW_IOU = 0.3
# ... and neither side changed by more than this many pixels.
#
# This and the next two count pixels of the detector's own picture, not of the full
# resolution: box edges are whole pixels, and the jitter of a pixel they allow does not
# shrink with the processing scale.
_FOLLOW_RESIZE_PX = 2
# A box this far or farther from the picture's border is a whole vehicle, which may be held later.
_WHOLE_MARGIN_PX = 2
# At rest: no edge of its box moved by more than this since the frame before (a long
# truck at speed overlaps its last box by more than ``_STILL_IOU`` too).
_REST_PX = 1.0


# A patch stays at its last place unless its squared error there exceeds the best match's by more than
# this factor and this margin (squared grey levels): a flat patch matches as well a pixel off.
_MATCH_STAY_RATIO = 1.01
_MATCH_STAY_MARGIN = 1.0
# A held vehicle's score is its last one times this (once, on its first held frame): it is remembered, not seen.
_HELD_SCORE_FACTOR = 0.5
# A remembered vehicle whose box overlaps a fresh one by more than this IoU is seen again, not held.
_FRESH_IOU = 0.1
# A vehicle is still (may be held) when its box overlaps its box of the frame before by at least this IoU.
_STILL_IOU = 0.85
# Two patches are both flat (their correlation means nothing) below this standard deviation (grey levels) ...
_FLAT_STD = 2.0
# ... and then agree when their mean levels differ by less than this (grey levels).
_FLAT_LEVEL_DIFF = 10.0
# A held vehicle touches a part when its box comes within this many px of the part's box.
_TOUCH_PX = 2

# Strips a vehicle's blurred edge before counting how much of it turned to road.
_HOLD_CORE_KERNEL = np.ones((3, 3), np.uint8)


# The margin around a vehicle at rest taken out of its blob with it (its blurred edge).
_HOLD_CUT_KERNEL = np.ones((3, 3), np.uint8)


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


def _in_larger_blob(labels: np.ndarray, stats: np.ndarray, own: np.ndarray, x: int, y: int) -> bool:
    """Whether a vehicle's pixels ``own`` placed at ``(x, y)`` lie in a blob larger than it.

    At least ``_HOLD_STILL_SHOWN`` of them must still be foreground (else the vehicle left,
    or the plain hold sees to it), and the blob most of them fall in must
    hold at least ``_HOLD_INSIDE_AREA`` times as many pixels.
    """
    lab = labels[y : y + own.shape[0], x : x + own.shape[1]][own]
    lab = lab[lab > 0]
    n_own = int(np.count_nonzero(own))
    if len(lab) < _HOLD_STILL_SHOWN * n_own:
        return False
    return bool(stats[int(np.bincount(lab).argmax()), cv2.CC_STAT_AREA] >= _HOLD_INSIDE_AREA * n_own)


def _ncc(a: np.ndarray, b: np.ndarray) -> float:
    """Normalised cross-correlation; for two flat patches, 1 when their levels agree."""
    a = a.astype(np.float32)
    b = b.astype(np.float32)
    if a.std() < _FLAT_STD and b.std() < _FLAT_STD:
        return 1.0 if abs(float(a.mean()) - float(b.mean())) < _FLAT_LEVEL_DIFF else 0.0
    a, b = a - a.mean(), b - b.mean()
    d = float(np.sqrt((a * a).sum() * (b * b).sum()))
    return float((a * b).sum() / d) if d > 1e-6 else 0.0




class Holding:
    """The holding steps of :class:`~dtdata.detect.motion.MotionDetector`."""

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
        r = self._search_px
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
            dx, dy = (0, 0) if err[r, r] <= _MATCH_STAY_RATIO * err[my, mx] + _MATCH_STAY_MARGIN else (mx - r, my - r)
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
            h.score = _HELD_SCORE_FACTOR * h.score if h.held_frames == 1 else h.score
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
        """The vehicles held inside a blob whose boxes come within ``_TOUCH_PX`` of a part's pixels' box."""
        lo, hi = pixel_range(pts)
        out = []
        for h in inside:
            x1, y1, x2, y2 = (int(v) for v in h.box)
            m = _TOUCH_PX
            if not (x1 > hi[0] + m or x2 < lo[0] - m or y1 > hi[1] + m or y2 < lo[1] - m):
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
            if len(fresh) and iou_matrix(h.box, fresh)[0].max() > _FRESH_IOU:
                continue
            x1, y1, x2, y2 = h.box
            patch = grey[y1:y2, x1:x2]
            if patch.shape != h.template.shape or _ncc(patch, h.template) < self.hold_ncc:
                continue
            h.held_frames += 1
            h.score = _HELD_SCORE_FACTOR * h.score if h.held_frames == 1 else h.score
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
            m = _WHOLE_MARGIN_PX
            inside = x1 > m and y1 > m and x2 < w_img - m and y2 < h_img - m
            still = rest = False
            velocity = None
            if inside and len(old):
                overlap = iou_matrix(b, old)[0]
                j = int(np.argmax(overlap))
                still = bool(overlap[j] >= _STILL_IOU)
                # At rest: no edge moved by more than a pixel (a long truck at speed
                # overlaps its last box by more than _STILL_IOU too).
                rest = still and float(np.abs(b - old[j]).max()) <= _REST_PX
                step = b - old[j]
                if (
                    self.view.follows_inside
                    and alone[k]
                    and not rest
                    and overlap[j] >= _FOLLOW_IOU
                    and abs(int(step[2] - step[0])) <= _FOLLOW_RESIZE_PX
                    and abs(int(step[3] - step[1])) <= _FOLLOW_RESIZE_PX
                ):
                    # Moving, seen alone, and the same size as its box the frame before.
                    velocity = np.array([step[0] + step[2], step[1] + step[3]], np.float64) / 2.0
            own = None
            if (rest or velocity is not None) and self.view.follows_inside:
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
