"""Blobs to vehicles: pieces joined, blobs too large for one vehicle cut.

Top-down, a blob too long or too wide for one vehicle is split where its
foreground is thinnest, or at its sharpest change of colour; pieces close
together with evidence between them are joined. In oblique views blobs are
sized by their footprint and vehicles side by side are cut where the near
one's silhouette ends (:mod:`dtdata.detect.motion.split`).
"""

from __future__ import annotations

from collections import Counter

import cv2
import numpy as np

from dtdata.detect.motion.split import (
    Footprint,
    Silhouettes,
    _jumps,
    blob_raster,
    fill_holes,
    min_area_rect,
    nonzero_pixels,
    pixel_range,
)
from dtdata.detect.motion.views import TOUCH_EXTRA_WIDTH_M
from dtdata.ground_map import metres_per_px
from dtdata.vehicles import MAX_VEHICLE_LENGTH_M, VEHICLE_DIMS_M

# Shortest footprint (m) that is split as vehicles side by side in an oblique view: half a
# car. A shorter piece (a truck's cab set off by a row of road-coloured pixels) is left
# whole for the joining of pieces.
_MIN_SIDE_BY_SIDE_M = VEHICLE_DIMS_M["car"][0] / 2.0


# How much wider (m) than one vehicle the footprint of a vehicle taller than its class may come out.
_TALLER_M = 1.0
# Width (m) of road that the far part of an oblique cut of vehicles side by side shows at least.
_FAR_MIN_WIDTH_M = 1.0
# Radius (m) of the erosion that breaks a blob at its thin bridges: a bridge thinner than a metre
# (touching corners, a shadow between them) joins two vehicles, not one vehicle's parts.
_BRIDGE_RADIUS_M = 0.5
# Least share of ``min_area_m2`` (the smallest vehicle's area) that a core left by that erosion holds to
# count: the erosion takes most of a small vehicle's pixels.
_BRIDGE_CORE_SHARE = 0.3
# Parts split at bridges stay apart only when their centres lie at least this far apart (m) across
# (too wide) or along (too long) the largest part's long axis: a truck's cab and trailer lie in line.
_PARTS_APART_M = 1.0
# The profile of a blob is smoothed by this moving mean (over 3 px) before its thinnest place is looked for.
_PROFILE_KERNEL = np.ones(3) / 3.0
# A profile's thinnest place is a cut when it dips below this share of the thinner part's peak.
_CUT_DIP = 0.6
# Smallest change of mean colour (grey levels) along a blob that a cut is made at where its profile has
# no dip (vehicles touching): well above the shading across one vehicle's roof.
_MIN_CUT_EDGE = 25.0
# Least extent (m) of each part of a cut across a blob: a little under a car's width (1.8 m) ...
_MIN_PART_ACROSS_M = 1.5
# ... and of a cut along it: over half a car's length (4.5 m).
_MIN_PART_ALONG_M = 2.5
# A blob narrower than this (m) is no truck or bus (2.5 m wide, a van 2.0 m): longer than a car, it is cut along.
_NARROW_M = 2.2
# Most rounds of cutting a blob gets (each cuts every part still too large in two or more): a bound on
# the work for a blob that no cut resolves.
_MAX_SPLIT_DEPTH = 4
# Pieces whose boxes lie within this (m) of each other may be joined.
_JOIN_REACH_M = 1.0
# Pixels between two pieces that are joined without touching differ from the background by at least this
# share of ``low_threshold`` on average: road between two queued cars does not.
_GAP_EVIDENCE = 0.75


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


def _long_axis(pts: np.ndarray) -> np.ndarray:
    """Unit vector of a blob's long axis: the principal direction of its pixels."""
    evals, evecs = np.linalg.eigh(np.cov(pts.T.astype(np.float64)))
    return evecs[:, int(np.argmax(evals))]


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
    cores = [i for i in range(1, n) if stats[i, cv2.CC_STAT_AREA] >= _BRIDGE_CORE_SHARE * min_core_px]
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

    The cut is made where the profile dips below ``_CUT_DIP`` of the thinner of
    the two parts' peaks and both parts are at least ``min_part_px`` long; where
    there is no such dip (vehicles touching in the picture), at the sharpest
    change of mean colour along ``direction`` if it reaches ``_MIN_CUT_EDGE``.
    """
    s = pts @ direction
    lo = s.min()
    bins = np.floor(s - lo).astype(int)
    prof = np.bincount(bins).astype(np.float64)
    if len(prof) < 2 * min_part_px + 1:
        return [pts]
    prof = np.convolve(prof, _PROFILE_KERNEL, mode="same")
    a, b = int(np.ceil(min_part_px)), len(prof) - int(np.ceil(min_part_px))
    if b <= a:
        return [pts]
    i = a + int(np.argmin(prof[a:b]))
    peak = min(prof[:i].max(), prof[i + 1 :].max())
    if prof[i] <= _CUT_DIP * peak:
        return [pts[bins < i], pts[bins >= i]]
    if frame is None:
        return [pts]
    colours = frame[pts[:, 1], pts[:, 0]].astype(np.float64)
    counts = np.maximum(np.bincount(bins, minlength=len(prof)), 1)[:, None]
    mean = np.stack([np.bincount(bins, colours[:, c], minlength=len(prof)) for c in range(3)], 1) / counts
    # Compare the colour a few bins before and after each place (edges are blurred).
    jump = _jumps(mean)
    i = a + int(np.argmax(jump[a:b]))
    if jump[i] < _MIN_CUT_EDGE:
        return [pts]
    return [pts[bins < i], pts[bins >= i]]


class Blobs:
    """The blob joining and cutting steps of :class:`~dtdata.detect.motion.MotionDetector`."""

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
        footprints = self.view.footprints(self, blobs)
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
            else:
                parts = self.view.split(self, pts, fp)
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

        Two blobs are joined when they lie within ``_JOIN_REACH_M`` of each
        other, their union is no wider than one vehicle and no longer than
        ``MAX_VEHICLE_LENGTH_M``, and the pixels between them still differ from
        the background by ``_GAP_EVIDENCE`` of ``low_threshold`` on average
        (road between two queued cars does not). In top-down views blobs no more than ``views.TOUCH_M`` apart need no
        such evidence, and may be ``views.TOUCH_EXTRA_WIDTH_M`` wider than
        ``max_vehicle_width_m`` together. Blobs too small for a vehicle take part too, and are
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
            reach = _JOIN_REACH_M / mpp
            gx = np.maximum(boxes[:, 0] - boxes[i, 2], boxes[i, 0] - boxes[:, 2])
            gy = np.maximum(boxes[:, 1] - boxes[i, 3], boxes[i, 1] - boxes[:, 3])
            for j in np.flatnonzero((gx <= reach) & (gy <= reach)):
                cut_apart = self.view.keeps_cuts_apart and comp[i] == comp[j]
                if j <= i or find(i) == find(int(j)) or cut_apart:
                    continue
                a, b = find(i), find(int(j))
                union = np.concatenate([blobs[k] for k in range(len(blobs)) if find(k) in (a, b)])
                # Seen from above, a gap of less than half a metre is a low-contrast band
                # of one roof: no evidence is needed across it (TopDownView.joinable).
                fits, touching = self.view.joinable(self, union, max(gx[j], gy[j]) * mpp)
                if not fits:
                    continue
                if not touching and _gap_evidence(union, diff) < _GAP_EVIDENCE * self.low_threshold:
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
        too_long = (width_m < _NARROW_M and length_m > self.max_car_length_m) or length_m > MAX_VEHICLE_LENGTH_M
        if depth >= _MAX_SPLIT_DEPTH or not (too_wide or too_long):
            return [pts]
        parts = _split_bridges(pts, max(1, int(round(_BRIDGE_RADIUS_M / mpp))), self.min_area_m2 / (mpp * mpp))
        if len(parts) >= 2 and too_wide != too_long:
            # Only too wide: the vehicles lie side by side, so the parts must
            # be a metre apart across the largest part's long axis (a truck's
            # cab joins its trailer by a thin place in line with it, and a
            # top-down truck often looks too wide by its side); only too
            # long: a metre apart along it.
            main = _long_axis(max(parts, key=len))
            axis = np.array([-main[1], main[0]]) if too_wide else main
            if np.ptp([p.mean(axis=0) @ axis for p in parts]) * mpp < _PARTS_APART_M:
                parts = [pts]
        if len(parts) < 2:
            along = _long_axis(pts)
            across = np.array([-along[1], along[0]])
            colour = self._frame if self.colour_cut else None
            if too_wide:
                # A colour cut across only for clearly two vehicles wide: a truck's
                # side, seen off-nadir, widens it (by up to the width that pieces
                # touching may add, views.TOUCH_EXTRA_WIDTH_M) and differs from its roof.
                wide = width_m > self.max_vehicle_width_m + TOUCH_EXTRA_WIDTH_M
                parts = _cut(pts, across, _MIN_PART_ACROSS_M / mpp, colour if wide else None)
            if len(parts) < 2 and too_long:
                parts = _cut(pts, along, _MIN_PART_ALONG_M / mpp, colour)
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
        too_long = fp.length_m > MAX_VEHICLE_LENGTH_M or (
            fp.length_m > self.max_car_length_m and not too_wide and not sil.looks_tall(pts, fp)
        )
        if depth >= _MAX_SPLIT_DEPTH:
            return self._unresolved_part(pts) if too_wide or too_long else [pts]
        if not (too_wide or too_long):
            if fp.length_m <= self.max_car_length_m:
                return [pts]
            # A truck or bus: a car in the far lane may show beyond one of its ends.
            cut = sil.cut_side_by_side(pts, fp, self._frame, _FAR_MIN_WIDTH_M, beside_only=True, fg=self._mask)
            if cut is None:
                return [pts]
            near, far, hidden = cut
            return [near, np.concatenate([far, hidden])]
        parts = _split_bridges(pts, max(1, int(round(_BRIDGE_RADIUS_M / mpp))), self.min_area_m2 / (mpp * mpp), fill=True)
        if len(parts) < 2 and too_wide:
            cut = sil.cut_side_by_side(pts, fp, self._frame, _FAR_MIN_WIDTH_M, fg=self._mask)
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
            parts = _cut(pts, t, _MIN_PART_ALONG_M * px_per_m, self._frame)
        if len(parts) < 2:
            return self._unresolved_part(pts)
        return [q for p in parts for q in self._split_seen(p, sil, depth + 1)]
