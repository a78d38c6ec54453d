"""The two kinds of view the motion detector knows: from straight above, and oblique with a camera model.

The detector's steps are the same in both; where a view needs its own rule,
the detector asks its view (``MotionDetector.view``):

============================  ======================================  =====================================
step                          :class:`TopDownView`                    :class:`ObliqueView`
============================  ======================================  =====================================
blob heading                  from the blob's own shape               single vehicles first set the usual
                                                                      heading (:meth:`ObliqueView.footprints`)
too large for one vehicle     thin places, then colour edges          the camera's silhouettes
                              (:meth:`~.blobs.Blobs._split`)          (:meth:`~.blobs.Blobs._split_seen`)
joining pieces                within one vehicle's width and the      within one silhouette
                              longest length; a gap under
                              ``TOUCH_M`` needs no evidence
blobs at the picture's end    not split (mostly one cut vehicle)      split (often hold a neighbour too)
vehicles at rest in a queue   --                                      held inside its blob
                                                                      (:mod:`~dtdata.detect.motion.hold`)
box edges                     the blob's box                          each edge at half contrast
shadows                       darker road of the same colour          ... whose texture also follows the road's
============================  ======================================  =====================================

A view without a camera model (``TopDownView``) also serves oblique flights
without a calibration, with ``colour_cut`` off (a vehicle's roof and sides
differ in colour there).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import cv2
import numpy as np

from dtdata.detect.motion.split import Footprint, Silhouettes, min_area_rect, pixel_range
from dtdata.vehicles import MAX_VEHICLE_LENGTH_M

if TYPE_CHECKING:
    from dtdata.detect.motion.detector import MotionDetector

__all__ = ["TopDownView", "ObliqueView", "half_contrast_edges"]

#: Pieces at most this far apart (m) in a top-down view are joined without
#: evidence between them: a band of a roof as grey as the road, not the gap
#: between two queued vehicles (a metre or more).
TOUCH_M = 0.4
#: ... and together they may be this much wider (m) than one vehicle, as a truck
#: seen with its side is before a split.
TOUCH_EXTRA_WIDTH_M = 1.0
#: Rows and columns (full-resolution px) at the picture's border that count as its end.
EDGE_BAND_PX = 2
#: Width (full-resolution px) of the band inside the edge of what a warped frame covers
#: that counts as its end.
EDGE_REACH_PX = 5
#: A footprint at least this wide and long (m), and no wider than ``max_vehicle_width_m`` nor
#: longer than ``max_car_length_m``, is a single vehicle's: it sets the usual heading of an oblique view.
SINGLE_MIN_WIDTH_M = 1.2
SINGLE_MIN_LENGTH_M = 3.0


class TopDownView:
    """Rules for a view without a camera model: from straight above.

    Args:
        colour_cut: Cut a too-long or too-wide blob with no thin place at its
            sharpest change of colour; parts cut apart are then not joined again.
    """

    #: Whether vehicles are followed inside larger blobs (held at rest in a queue, or moving).
    follows_inside = False
    #: Whether a shadow must also keep the road's texture pattern.
    correlate_shadows = False

    def __init__(self, colour_cut: bool = True) -> None:
        self.colour_cut = colour_cut

    @property
    def keeps_cuts_apart(self) -> bool:
        """Whether parts cut from one blob stay apart when pieces are joined."""
        return self.colour_cut

    def footprints(self, det: MotionDetector, blobs: list[tuple[int, np.ndarray]]) -> list[Footprint | None]:
        """Footprints of the frame's blobs, where the view measures them first (none from above)."""
        return [None] * len(blobs)

    def split(self, det: MotionDetector, pts: np.ndarray, fp: Footprint | None) -> list[np.ndarray]:
        """A blob as one or more vehicles."""
        return det._split(pts)

    def joinable(self, det: MotionDetector, union: np.ndarray, gap_m: float) -> tuple[bool, bool]:
        """Whether pieces with ``gap_m`` between them may be one vehicle, and whether they need no evidence."""
        touching = gap_m <= TOUCH_M
        (ux, uy), (rw, rh), _ = min_area_rect(union)
        m = det._metres_per_px(ux, uy)
        widest = det.max_vehicle_width_m + (TOUCH_EXTRA_WIDTH_M if touching else 0.0)
        fits = not (min(rw, rh) * m > widest or max(rw, rh) * m > MAX_VEHICLE_LENGTH_M)
        return fits, touching

    def picture_end(self, det: MotionDetector, mask: np.ndarray, valid: np.ndarray | None) -> np.ndarray | None:
        """Where the picture ends (its border, the edge of what a warped frame covers): blobs there are not split."""
        if det.to_ground is None:
            return None
        b = det.config.px_int(EDGE_BAND_PX)
        edge = np.zeros(mask.shape, np.uint8)
        edge[:b], edge[-b:], edge[:, :b], edge[:, -b:] = 1, 1, 1, 1
        if valid is not None:
            edge |= cv2.dilate((valid == 0).view(np.uint8), det.config.kernel(EDGE_REACH_PX))
        return edge

    def hold_inside(self, det: MotionDetector, grey: np.ndarray, mask: np.ndarray) -> tuple[list[Any], np.ndarray]:
        """Vehicles followed inside larger blobs, and the mask without them (none from above)."""
        return [], mask

    def box_edges(self, pts: np.ndarray, diff: np.ndarray, box: tuple[int, int, int, int]) -> np.ndarray:
        """The box returned for a part: from above the sides lie evenly around the footprint,
        so a blur margin hardly moves its centre, and the blob's box is kept."""
        x1, y1, x2, y2 = box
        return np.array([x1 - 0.5, y1 - 0.5, x2 - 0.5, y2 - 0.5], np.float64)

    def blob_ids(self, ids: list[int]) -> np.ndarray | None:
        """Per detection, the blob it was cut from, where the tracker should keep such parts apart."""
        return None


class ObliqueView(TopDownView):
    """Rules for an oblique view with a camera model (the silhouettes of vehicles it sees).

    Args:
        silhouettes: Vehicle silhouettes in reference pixels, from the camera
            and the ground mapping.
    """

    follows_inside = True
    correlate_shadows = True

    def __init__(self, silhouettes: Silhouettes) -> None:
        super().__init__(colour_cut=False)
        self.silhouettes = silhouettes

    @property
    def keeps_cuts_apart(self) -> bool:
        """Parts the silhouettes cut apart stay apart."""
        return True

    def footprints(self, det: MotionDetector, blobs: list[tuple[int, np.ndarray]]) -> list[Footprint | None]:
        """Footprints of the frame's blobs; the single vehicles among them set the usual heading
        of blobs whose own shape does not tell it (two cars side by side)."""
        if det.to_ground is None:
            return [None] * len(blobs)
        out: list[Footprint | None] = []
        for _, pts in blobs:
            fp = self.silhouettes.footprint(pts)[0]
            out.append(fp)
            whole = SINGLE_MIN_WIDTH_M <= fp.width_m <= det.max_vehicle_width_m and (
                SINGLE_MIN_LENGTH_M <= fp.length_m <= det.max_car_length_m
            )
            if fp.elongated and whole:
                self.silhouettes.note_heading(fp.heading)
        return out

    def split(self, det: MotionDetector, pts: np.ndarray, fp: Footprint | None) -> list[np.ndarray]:
        """A blob as one or more vehicles, by its footprint and the silhouettes."""
        return det._split_seen(pts, self.silhouettes, 0, fp)

    def joinable(self, det: MotionDetector, union: np.ndarray, gap_m: float) -> tuple[bool, bool]:
        """Pieces of one vehicle fit in its silhouette; vehicles in neighbouring lanes touch in
        the picture, so touching is no sign of one vehicle."""
        return self.silhouettes.fits_one(union), False

    def picture_end(self, det: MotionDetector, mask: np.ndarray, valid: np.ndarray | None) -> np.ndarray | None:
        """Blobs at the picture's end are split as any other (seen obliquely they often hold a neighbour)."""
        return None

    def hold_inside(self, det: MotionDetector, grey: np.ndarray, mask: np.ndarray) -> tuple[list[Any], np.ndarray]:
        """Vehicles at rest in a queue, or moving and followed, taken out of their larger blob."""
        return det._hold_inside(grey, mask)

    def box_edges(self, pts: np.ndarray, diff: np.ndarray, box: tuple[int, int, int, int]) -> np.ndarray:
        """The footprint fit reads each edge on its own: each at half the part's contrast."""
        return half_contrast_edges(pts, diff)

    def blob_ids(self, ids: list[int]) -> np.ndarray | None:
        """Vehicles overlap in the picture: parts the silhouettes cut apart stay apart in tracking."""
        return np.array(ids, np.int64)



def half_contrast_edges(pts: np.ndarray, diff: np.ndarray, reach: int = 3) -> np.ndarray:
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
