"""Blob sizes and splitting that know the camera: vehicles seen obliquely.

Seen obliquely, a vehicle's blob is not its footprint: the roof and the
sides facing the camera lie above the road, so the ground homography maps
them beyond the vehicle, and a blob's ground extent is inflated by about
``height / tan(depression angle)`` (1.3 m for a car at 50 degrees). Two cars
in neighbouring lanes touch in the picture although a lane lies between
them on the road; a truck looks as wide as two cars.

For a cuboid, the silhouette is the footprint swept along the image vector
``v`` from a ground point to the point ``height`` above it (Minkowski sum),
so eroding the blob along that segment gives back the footprint (exact for
a convex vehicle). :class:`Silhouettes` does this with the reference camera
recovered from the calibration (:func:`dtdata.geometry.ground.camera_from_calibration`)
and the class-typical height of a vehicle as long as the blob
(:data:`dtdata.vehicles.VEHICLE_DIMS_M`): the footprint, mapped to the ground
pixel by pixel, gives the blob's length and width in metres without the
height in them. A blob whose footprint is too wide for one vehicle is cut
along the direction of travel where the silhouette of the near vehicle
(the one nearer the camera, which nothing hides) ends, at the sharpest
change of colour within a window around that predicted place: the far
vehicle's bottom is hidden behind the near one's roof, so no profile of
the blob thins there. The direction of travel is the footprint's long axis
when the footprint is one vehicle wide along it and fills its rectangle;
otherwise (two cars side by side) it is the direction that recent single
vehicles had. A long blob is one truck when it stands as tall in the
picture as a truck's silhouette (:meth:`Silhouettes.looks_tall`), else a
row of vehicles nose to tail; pieces of one vehicle are joined when they fit
in one silhouette (:meth:`Silhouettes.fits_one`).

Example:
    >>> from dtdata.geometry.ground import camera_from_calibration  # doctest: +SKIP
    >>> cam = camera_from_calibration(cal, (1920, 1080), "oblique", altitude=50.0)  # doctest: +SKIP
    >>> sil = Silhouettes(reference_projection(cam, cal.lens), cal.to_ground)  # doctest: +SKIP
    >>> fp = sil.footprint(blob_pixels)  # doctest: +SKIP
    >>> fp.length_m, fp.width_m  # doctest: +SKIP
    (4.4, 1.8)
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import cv2
import numpy as np

from dtdata.detect.motion.config import MotionConfig
from dtdata.ground_map import metres_per_px
from dtdata.vehicles import MAX_VEHICLE_LENGTH_M, VEHICLE_DIMS_M, class_by_length

__all__ = ["Footprint", "Silhouettes"]

Project3d = Callable[[np.ndarray], np.ndarray]
ToGround = Callable[[np.ndarray], np.ndarray]

# A footprint is taken as elongated (its long axis is the heading) above this ratio of length to width.
_ELONGATED = 1.9
# Least share of its rectangle that a footprint fills to give its own heading.
_MIN_FILL = 0.6
# Weight of a new heading in the running estimate of the usual heading.
_HEADING_RATE = 0.05
# Tolerance of the predicted place of the cut between two vehicles, as a
# share of the near vehicle's footprint width in the picture.
_CUT_WINDOW = 0.45
# How much wider than the predicted silhouette the pieces of one vehicle may be.
_FIT_SLACK = 1.15
# Smallest change of mean colour (grey levels) that counts as a vehicle's edge.
_MIN_EDGE = 12.0
# Smallest change of mean hue (chromaticity, 0-1) that counts as the edge between two vehicles.
_MIN_HUE_EDGE = 0.08
# Longest near vehicle (m) taken to be painted one colour (a car or van; not a truck or bus).
_ONE_COLOUR_M = 6.5
# The near vehicle shows at least this share of its predicted silhouette across the heading.
_MIN_SHOWN = 0.4
# Share of a near vehicle's columns that must end on road (not on a nearer vehicle) for its lower side to be road-coloured.
_ROAD_BELOW = 0.8
# A far vehicle seen only beside the near one along the heading shows at least this share of a car's silhouette.
_BESIDE_MIN_SHARE = 0.3
# How much taller than its class a vehicle may be, as a share of the class height.
_HEIGHT_SLACK = 0.15
# A band of the far part along the near vehicle's top, longer than this many car lengths, is the near vehicle's roof.
_BAND_MIN_CARS = 1.25
# A band above the near vehicle at least this many car lengths long, filling this share of its columns, is a far car's roof.
_ROOF_MIN_CARS = 0.6
_ROOF_FILL = 0.8
# Least length of the running mean of single vehicles' doubled heading angles (unit vectors) for a usual
# heading: shorter, the vehicles seen so far disagree about it.
_USUAL_MIN_LENGTH = 0.2
# A class's own height replaces a car's in the erosion when it keeps at least this share of the car-eroded
# footprint's pixels (eroding nearly all of the blob away, the taller class does not fit it).
_CLASS_ERODE_MIN_SHARE = 0.2
# An eroded blob that keeps less than this share of its pixels is thinner than a vehicle's height (only a
# roof or a side is seen): it is measured uneroded.
_MIN_CORE_SHARE = 0.1
# Fewest pixels (px) a part has to count (an eroded core, either side of a cut, a roof band): fewer have no shape.
_MIN_PART_PX = 3
# Percentiles taken as a part's lowest and highest place along an image axis, so that a few stray pixels
# at its rim do not count.
_LOW_PCT = 1.0
_HIGH_PCT = 99.0
# Width (px) of a vehicle's blurred edge in the picture: the slack of a place measured at a part's rim or predicted there.
_EDGE_PX = 2.0
# The near vehicle's lowest rows: this share of a car's footprint across the heading above the blob's lowest
# pixel, which only the near vehicle's side nearest the camera reaches.
_NEAR_BAND_SHARE = 0.8
# The far part shows at least this share of its predicted silhouette across the heading (not a sliver above
# a taller near vehicle).
_FAR_MIN_SHOWN = 0.5
# Percentile of where its columns end taken as the top of a band of the near vehicle's roof left in the far
# part (the highest columns are the far vehicle's, bordering it).
_BAND_TOP_PCT = 95.0
# A vehicle of a measured length has its class's sizes, with the length held to at least this (m) ...
_MIN_LENGTH_M = 1.0
# ... and at most this many times its class's length (a longer extent holds more than the vehicle).
_MAX_CLASS_LENGTH = 1.5
# A change of colour is measured between the lines this many before and after each place (lines), as a
# vehicle's edge is blurred over about as many.
_JUMP_STEP = 2
# Fewest lines across a blob for its sharpest change of colour to be looked for (two places between the steps).
_MIN_EDGE_LINES = 6
# Share by which a change of colour at the end of the cut's window is weighted down (quadratically, from
# none at the predicted place): an edge of the near vehicle's own roof near an end loses to one in the middle.
_END_DISCOUNT = 0.5


def pixel_range(pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lowest and highest ``x, y`` of a (K, 2) point array, as ``pts.min(axis=0), pts.max(axis=0)``.

    Reducing each column on its own is an order of magnitude faster than
    reducing over the rows of a (K, 2) array.
    """
    x, y = pts[:, 0], pts[:, 1]
    return np.array([x.min(), y.min()]), np.array([x.max(), y.max()])


def nonzero_pixels(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``np.nonzero`` of a 2-D uint8 or bool mask: rows and columns (int64), in the same order.

    OpenCV's scan is an order of magnitude faster than numpy's on a frame.
    """
    m = mask.view(np.uint8) if mask.dtype == bool else mask
    found = cv2.findNonZero(m)
    if found is None:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    xs, ys = found.reshape(-1, 2).T.astype(np.int64)
    return ys, xs


def blob_raster(pts: np.ndarray, pad_x: int = 0, pad_y: int = 0, value: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """A blob's integer pixels (K, 2) drawn as ``value`` in a uint8 image around them.

    The image spans the blob's box with ``pad_x`` and ``pad_y`` empty
    columns and rows on either side. Returns it and the pixel coordinates
    ``x, y`` of its top-left pixel.
    """
    lo, hi = pixel_range(pts)
    origin = lo - (pad_x, pad_y)
    w, h = hi - lo + 1
    img = np.zeros((int(h) + 2 * pad_y, int(w) + 2 * pad_x), np.uint8)
    img[pts[:, 1] - origin[1], pts[:, 0] - origin[0]] = value
    return img, origin


def fill_holes(img: np.ndarray, value: int = 1) -> np.ndarray:
    """A binary uint8 image with its holes (zeros that the border's zeros do not reach) set to ``value``.

    The image must have a zero border (a padded :func:`blob_raster`).
    """
    outside = np.zeros((img.shape[0] + 2, img.shape[1] + 2), np.uint8)
    cv2.floodFill(img.copy(), outside, (0, 0), 1, flags=4 | cv2.FLOODFILL_MASK_ONLY)
    out = img.copy()
    out[(img == 0) & (outside[1:-1, 1:-1] == 0)] = value
    return out


def min_area_rect(pts: np.ndarray) -> tuple[tuple[float, float], tuple[float, float], float]:
    """``cv2.minAreaRect`` of a blob's integer pixels (K, 2), from their outer contours.

    The convex hull of the pixels is that of their outer boundary, so the
    rectangle is the same as from every pixel, at a fraction of the cost.
    """
    m, lo = blob_raster(pts)
    contours, _ = cv2.findContours(m, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    return cv2.minAreaRect((np.concatenate(contours).reshape(-1, 2) + lo).astype(np.float32))



def class_dims(length_m: float) -> tuple[float, float, float]:
    """Typical (length, width, height) in metres of a vehicle whose footprint is ``length_m`` long."""
    return VEHICLE_DIMS_M[class_by_length(length_m)]


@dataclass(frozen=True)
class Footprint:
    """A blob's footprint on the road.

    Attributes:
        length_m: Extent along the heading, m.
        width_m: Extent across it, m.
        area_m2: Ground area of the footprint, m².
        heading: Unit ground vector (2,) of the heading (sign arbitrary).
        centre: Ground centre (2,) of the footprint, m.
        height_m: Vehicle height the blob was eroded by.
        elongated: Whether the heading came from the footprint's own shape
            (elongated and one vehicle wide), not from the usual heading.
    """

    length_m: float
    width_m: float
    area_m2: float
    heading: np.ndarray
    centre: np.ndarray
    height_m: float
    elongated: bool


class Silhouettes:
    """Vehicle silhouettes in reference pixels, from the camera and the ground mapping.

    Args:
        project: Ground points (N, 3) in metres to reference pixels (N, 2)
            (:func:`dtdata.geometry.ground.reference_projection`).
        to_ground: Reference pixels (N, 2) to ground metres (N, 2).
        max_width_m: Widest footprint of one vehicle, m: a blob wider than
            this across its own long axis takes the usual heading instead.
    """

    def __init__(self, project: Project3d, to_ground: ToGround, max_width_m: float = MotionConfig.max_vehicle_width_m) -> None:
        self.project = project
        self.to_ground = to_ground
        self.max_width_m = float(max_width_m)
        # Running mean of (cos 2a, sin 2a) of the headings of single vehicles.
        self._usual = np.zeros(2)
        self._noted = 0

    # -- geometry ---------------------------------------------------------------

    def height_vector(self, ground_xy: np.ndarray, height_m: float) -> np.ndarray:
        """Image vector (2,) from a ground point to the point ``height_m`` above it."""
        x, y = float(ground_xy[0]), float(ground_xy[1])
        p = self.project(np.array([[x, y, 0.0], [x, y, height_m]]))
        return p[1] - p[0]

    def cuboid_px(self, centre: np.ndarray, heading: np.ndarray, dims: tuple[float, float, float]) -> np.ndarray:
        """Reference pixels (8, 2) of the corners of a vehicle cuboid standing on ``centre``."""
        length, width, height = dims
        d = np.asarray(heading, np.float64)
        e = np.array([-d[1], d[0]])
        corners = []
        for z in (0.0, height):
            for a, b in ((1, 1), (1, -1), (-1, -1), (-1, 1)):
                g = centre + a * length / 2 * d + b * width / 2 * e
                corners.append([g[0], g[1], z])
        return self.project(np.array(corners))

    @property
    def usual_heading(self) -> np.ndarray | None:
        """Unit ground vector of the heading single vehicles recently had (None before any)."""
        if np.linalg.norm(self._usual) < _USUAL_MIN_LENGTH:
            return None
        a = 0.5 * math.atan2(self._usual[1], self._usual[0])
        return np.array([math.cos(a), math.sin(a)])

    def note_heading(self, heading: np.ndarray) -> None:
        """Count the heading of a blob taken for one vehicle into :attr:`usual_heading`."""
        a = 2.0 * math.atan2(float(heading[1]), float(heading[0]))
        self._noted += 1
        rate = max(_HEADING_RATE, 1.0 / self._noted)  # the plain mean of the first ones
        self._usual = (1 - rate) * self._usual + rate * np.array([math.cos(a), math.sin(a)])

    # -- footprint ----------------------------------------------------------------

    def erode(self, pts: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Pixels (K, 2) of a blob whose segment to ``+ v`` lies wholly in the blob.

        Holes in the blob count as the blob's (parts of a vehicle of the road's
        colour, or a line along the edge between its roof and its side).
        """
        vx, vy = int(round(float(v[0]))), int(round(float(v[1])))
        if vx == 0 and vy == 0:
            return pts
        img, (x0, y0) = blob_raster(pts, abs(vx) + 1, abs(vy) + 1)
        img = fill_holes(img)
        kernel = np.zeros((abs(vy) + 1, abs(vx) + 1), np.uint8)
        ax, ay = (0 if vx >= 0 else -vx), (0 if vy >= 0 else -vy)
        cv2.line(kernel, (ax, ay), (ax + vx, ay + vy), 1, 1)
        er = cv2.erode(img, kernel, anchor=(ax, ay), borderType=cv2.BORDER_CONSTANT, borderValue=0)
        ys, xs = nonzero_pixels(er)
        return np.stack([xs + x0, ys + y0], axis=1)

    def footprint(self, pts: np.ndarray) -> tuple[Footprint, np.ndarray]:
        """The blob's footprint: its sizes and its pixels (K, 2).

        The blob is eroded by the height of a car; when what remains is as
        long as a van or a truck, again by that class's height.
        """
        c = sum(pixel_range(pts)) / 2.0
        centre = self.to_ground(c[None].astype(np.float64))[0]
        fp, fpx = self._measure(pts, centre, VEHICLE_DIMS_M["car"][2])
        h = class_dims(fp.length_m)[2]
        if h != fp.height_m:
            fp2, fpx2 = self._measure(pts, centre, h)
            if len(fpx2) >= _CLASS_ERODE_MIN_SHARE * len(fpx):
                fp, fpx = fp2, fpx2
        return fp, fpx

    def _measure(self, pts: np.ndarray, centre: np.ndarray, height_m: float) -> tuple[Footprint, np.ndarray]:
        v = self.height_vector(centre, height_m)
        core = self.erode(pts, v)
        if len(core) < _MIN_CORE_SHARE * len(pts) or len(core) < _MIN_PART_PX:
            core = pts  # thinner than a vehicle's height: only a roof or a side is seen
        g = self.to_ground(core.astype(np.float64))
        mean = g.mean(axis=0)
        evals, evecs = np.linalg.eigh(np.cov((g - mean).T) + 1e-9 * np.eye(2))
        main = evecs[:, 1]
        elongated = bool(evals[1] > _ELONGATED**2 * max(evals[0], 1e-12))
        px = float(metres_per_px(self.to_ground, core.mean(axis=0)[None])[0])

        def extents(d: np.ndarray) -> tuple[float, float]:
            s, t = (g - mean) @ d, (g - mean) @ np.array([-d[1], d[0]])
            return float(s.max() - s.min()) + px, float(t.max() - t.min()) + px

        heading = main
        length, width = extents(main)
        # Its own long axis is the heading of a blob that is one vehicle wide
        # along it and fills that rectangle as a vehicle does; two vehicles
        # side by side and offset are long diagonally, with empty corners.
        fill = len(core) * px * px / max(length * width, 1e-9)
        own = elongated and width <= self.max_width_m and fill >= _MIN_FILL
        usual = self.usual_heading
        if not own and usual is not None:
            heading = usual
            length, width = extents(usual)
        fp = Footprint(
            length_m=length,
            width_m=width,
            area_m2=float(len(core) * px * px),
            heading=heading,
            centre=mean,
            height_m=height_m,
            elongated=own,
        )
        return fp, core

    # -- cuts ---------------------------------------------------------------------

    def image_axes(self, fp: Footprint) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        """Image axes at the footprint.

        Returns:
            The unit image vectors of the heading and across it (towards the
            roof), the height vector, and pixels per metre along the heading.
        """
        c = fp.centre
        p = self.project(np.array([[c[0], c[1], 0.0], [c[0] + fp.heading[0], c[1] + fp.heading[1], 0.0]]))
        t = p[1] - p[0]
        scale = max(float(np.linalg.norm(t)), 1e-9)
        t = t / scale
        n = np.array([-t[1], t[0]])
        v = self.height_vector(c, fp.height_m)
        if n @ v < 0:
            n = -n
        return t, n, v, scale

    def cut_side_by_side(
        self,
        pts: np.ndarray,
        fp: Footprint,
        frame: np.ndarray | None,
        width_m: float,
        beside_only: bool = False,
        fg: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """Cut a blob of vehicles side by side into the near vehicle and the rest.

        The near vehicle (nearer the camera, on the side away from the roofs)
        is whole in the picture; its silhouette ends, across the heading, at
        its near edge plus the extent of a cuboid of its class seen there.
        The cut is made at the sharpest change of mean colour across the
        heading within a window around that place (``_CUT_WINDOW`` of the
        footprint's own extent in the picture), or at the predicted place
        when the picture shows no edge there.

        Where the near vehicle's silhouette leaves no room above it for a far
        one (or with ``beside_only``), a far vehicle can only show beyond one
        of its ends along the heading: at the end its roof does not overhang,
        the pixels beyond the reach of its cuboid are the far vehicle's, when
        they hold at least ``_BESIDE_MIN_SHARE`` of a car's silhouette; its
        part reaches back behind the near vehicle by a car's length (or its
        own) and takes in what shows above the near vehicle's silhouette
        there.

        Args:
            pts: (K, 2) blob pixels.
            fp: The blob's footprint.
            frame: The BGR frame (for the colour edge), or None.
            width_m: Width the far part at least has on the road (m).
            beside_only: Look only for a far vehicle beyond an end (a truck-long
                blob one vehicle wide).
            fg: The frame's foreground mask (non-zero = foreground), to tell
                road below the near vehicle from a nearer vehicle; without
                it the near vehicle's part holds only its blob's pixels.

        Returns:
            The near vehicle's pixels, the far part's, and the pixels of the
            near part where the far vehicle hides behind it (its silhouette
            reaches down by a whole vehicle, within its extent along the
            heading); None when no cut leaves two plausible parts.
        """
        t, n, v, ppm = self.image_axes(fp)
        r, s = pts @ n, pts @ t
        near = float(np.percentile(r, _LOW_PCT))
        # Where the near vehicle's silhouette ends on the road side, when its lower side is missing from the blob.
        road_side: float | None = None
        edge_g = self.to_ground(pts[r <= near + _EDGE_PX].mean(axis=0)[None].astype(np.float64))[0]
        # The near vehicle's length and place along the heading: those of the
        # blob's lowest rows, which nothing but the near vehicle reaches (its
        # side nearest the camera, within ``_NEAR_BAND_SHARE`` of a car's footprint).
        _, car_foot = self._extent(edge_g, fp.heading, VEHICLE_DIMS_M["car"], n)
        band = r <= near + max(_EDGE_PX, _NEAR_BAND_SHARE * car_foot)
        b_lo, b_hi = np.percentile(s[band], [_LOW_PCT, _HIGH_PCT])
        near_len = float(b_hi - b_lo + 1.0) / ppm
        # The near vehicle's footprint centre: half a width beyond its near edge on the road.
        across_g = np.array([-fp.heading[1], fp.heading[0]])
        # ``across_g`` must point away from the camera (towards the far side).
        probe = self.project(np.array([[*(edge_g + across_g), 0.0], [*edge_g, 0.0]]))
        if (probe[0] - probe[1]) @ n < 0:
            across_g = -across_g
        dims = _sized(near_len)
        centre = edge_g + across_g * dims[1] / 2.0
        predicted, foot = self._extent(centre, fp.heading, dims, n)
        lo = near + predicted - _CUT_WINDOW * foot
        hi = near + predicted + _CUT_WINDOW * foot
        top = float(np.percentile(r, _HIGH_PCT))
        # The far part must show at least ``width_m`` of road and half a
        # silhouette (not a sliver above a taller near vehicle).
        far_min = max(foot * width_m / dims[1], _FAR_MIN_SHOWN * predicted)
        hi = min(hi, top - far_min)
        # No room above the near vehicle's silhouette for a far one: a far
        # vehicle can then only show beside it, ahead or behind along the
        # heading (a car in the far lane beyond a truck's end).
        beside = beside_only or hi <= lo
        # Along the heading, the roof of the near vehicle is shifted by this (px, signed).
        shift = float(v @ t) * dims[2] / fp.height_m
        if beside:
            # How far the near vehicle's silhouette reaches beyond its nearest
            # edge at either end (its roof one way, its far side another). Only
            # at the end its roof does not overhang does its silhouette end
            # where its lowest rows do; beyond it is the far vehicle.
            corners = self.cuboid_px(centre, fp.heading, dims)
            cs, cr = corners @ t, corners[:4] @ n
            low = cs[:4][np.argsort(cr)[:2]]
            if shift >= 0:
                near_part = s >= b_lo - (low.min() - cs.min()) - _EDGE_PX
            else:
                near_part = s <= b_hi + (cs.max() - low.max()) + _EDGE_PX
        else:
            cut = float(np.clip(near + predicted, lo, hi))
            if frame is not None:
                found = _colour_edge(pts, r, frame, lo, hi, near + predicted)
                if found is not None:
                    cut = float(np.clip(found, lo, hi))
                elif near_len <= _ONE_COLOUR_M:
                    # The near car's lower side may be as grey as the road and
                    # missing from the blob: its silhouette then ends nearer
                    # than predicted, where the hue changes from its body to
                    # the far vehicle's, and reaches down beyond the blob by
                    # what is missing. (A car is painted one colour; a truck's
                    # or bus's side and roof often differ in hue.)
                    found = _hue_edge(pts, r, frame, near + _MIN_SHOWN * predicted, lo)
                    if found is not None:
                        cut, road_side = found, found - predicted
            # Beside the near vehicle (beyond its extent along the heading, widened
            # by its roof's shift) the pixels below the cut are the far vehicle's.
            near_part = (r < cut) & (s >= b_lo - abs(shift) - _EDGE_PX) & (s <= b_hi + abs(shift) + _EDGE_PX)
        far = ~near_part
        # The most a vehicle may stand above its class's silhouette, across the heading (px).
        slack = abs(float(self.height_vector(centre, _HEIGHT_SLACK * dims[2]) @ n))
        if not beside:
            # The near vehicle's silhouette along the heading, roof included, as tall as it may be.
            tallest = (dims[0], dims[1], dims[2] * (1.0 + _HEIGHT_SLACK))
            cs = self.cuboid_px(centre, fp.heading, tallest) @ t
            span = (float(cs.min()) - _EDGE_PX, float(cs.max()) + _EDGE_PX)
            near_part, far = self._taller_than_class(r, s, near_part, far, near + predicted, slack, ppm, span)
        roof_only = False
        if beside and (
            near_part.sum() < _MIN_PART_PX
            or far.sum() < max(float(_MIN_PART_PX), _BESIDE_MIN_SHARE * self.silhouette_area(centre, fp.heading, VEHICLE_DIMS_M["car"]))
        ):
            # Nothing beyond its ends: maybe a far car's roof above it.
            roof = self._roof_above(r, s, near + predicted, slack, ppm)
            if roof is None:
                return None
            near_part, far, roof_only = ~roof, roof, True
        if near_part.sum() < _MIN_PART_PX or far.sum() < _MIN_PART_PX:
            return None
        # The far vehicle's bottom is hidden behind the near one: its part
        # reaches down by a whole silhouette of its own class, within its
        # extent along the heading.
        s_lo, s_hi = np.percentile(s[far], [_LOW_PCT, _HIGH_PCT])
        far_dims = _sized((s_hi - s_lo + 1.0) / ppm)
        if beside and not roof_only:
            # Only its end beyond the near vehicle shows: it reaches behind it
            # by at least the silhouette of a car, seen where the far vehicle is.
            far_dims = _sized(max(far_dims[0], VEHICLE_DIMS_M["car"][0]))
            far_g = self.to_ground(pts[far].mean(axis=0)[None].astype(np.float64))[0]
            cs_far = self.cuboid_px(far_g, fp.heading, far_dims) @ t
            length_px = max(far_dims[0] * ppm, float(cs_far.max() - cs_far.min()))
            if shift >= 0:
                s_hi = max(s_hi, s_lo + length_px)
            else:
                s_lo = min(s_lo, s_hi - length_px)
            # What shows above the near vehicle's silhouette there is the far vehicle's too.
            above = near_part & (r >= near + predicted) & (s >= s_lo) & (s <= s_hi)
            near_part, far = near_part & ~above, far | above
        far_centre = centre + across_g * (dims[1] + far_dims[1]) / 2.0
        far_predicted, _ = self._extent(far_centre, fp.heading, far_dims, n)
        reach = float(np.percentile(r[far], _HIGH_PCT)) - far_predicted
        hidden = near_part & (r >= reach) & (s >= s_lo) & (s <= s_hi)
        near_pts = pts[near_part]
        if road_side is not None and fg is not None:
            near_pts = np.concatenate([near_pts, _unseen_side(near_pts, t, n, road_side, fg)])
        return near_pts, pts[far], pts[hidden]

    def hidden_behind(self, part: np.ndarray, near: np.ndarray, fp: Footprint) -> np.ndarray:
        """Pixels of ``near`` that hide the lower side of a far vehicle seen as ``part``.

        A far vehicle behind a nearer one shows only its upper side above it;
        its silhouette reaches down, by the extent of a cuboid of the class
        its length gives, into the near vehicle's pixels within its own
        extent along the heading (``fp``'s). Empty where ``part`` shows as
        much across the heading as a car's silhouette does there (it is
        whole, or a part cut in the wrong place, whose length says little
        about its class), or already reaches as far down as its silhouette.
        """
        t, n, _, ppm = self.image_axes(fp)
        r, s = part @ n, part @ t
        s_lo, s_hi = np.percentile(s, [_LOW_PCT, _HIGH_PCT])
        bottom, top = (float(v) for v in np.percentile(r, [_LOW_PCT, _HIGH_PCT]))
        # Where its lowest visible pixels meet the road plane: the predicted
        # extents hardly change over the few metres this is off by.
        ground = self.to_ground(part[r <= bottom + _EDGE_PX].mean(axis=0)[None].astype(np.float64))[0]
        car, _ = self._extent(ground, fp.heading, VEHICLE_DIMS_M["car"], n)
        if top - bottom + 1.0 >= car:
            return near[:0]
        predicted, _ = self._extent(ground, fp.heading, _sized((s_hi - s_lo + 1.0) / ppm), n)
        reach = top - predicted
        if reach >= bottom - 1.0:
            return near[:0]
        rn, sn = near @ n, near @ t
        return near[(rn >= reach) & (rn < bottom) & (sn >= s_lo) & (sn <= s_hi)]

    @staticmethod
    def _roof_above(r: np.ndarray, s: np.ndarray, top_r: float, slack: float, ppm: float) -> np.ndarray | None:
        """Pixels of a far car's roof showing above the near vehicle's silhouette, if any.

        A car in the far lane behind a truck or bus may show only a band of
        its roof above it. Pixels more than ``slack`` (``_HEIGHT_SLACK`` of
        the class height) above the predicted top ``top_r`` are such a band when they
        run along the heading for ``_ROOF_MIN_CARS`` to ``_BAND_MIN_CARS``
        car lengths (longer, it is the near vehicle's own roof, taller than
        its class) and fill most of that run; the far car's pixels are then
        all those above ``top_r`` within it.
        """
        above = r > top_r + slack
        if above.sum() < _MIN_PART_PX:
            return None
        s_lo, s_hi = np.percentile(s[above], [_LOW_PCT, _HIGH_PCT])
        car = VEHICLE_DIMS_M["car"][0] * ppm
        run = float(s_hi - s_lo + 1.0)
        if not _ROOF_MIN_CARS * car <= run <= _BAND_MIN_CARS * car:
            return None
        columns = np.unique(np.floor(s[above] - s_lo).astype(int))
        if len(columns) < _ROOF_FILL * run:
            return None
        return (r > top_r) & (s >= s_lo - _EDGE_PX) & (s <= s_hi + _EDGE_PX)

    @staticmethod
    def _taller_than_class(
        r: np.ndarray,
        s: np.ndarray,
        near_part: np.ndarray,
        far: np.ndarray,
        top_r: float,
        slack: float,
        ppm: float,
        span: tuple[float, float],
    ) -> tuple[np.ndarray, np.ndarray]:
        """Give the near vehicle back its roof where it is taller than its class.

        Trucks stand 3.2 to 4 m tall against the class's 3.5 m, so a cut at
        the predicted top of its silhouette can leave a band of its roof in
        the far part, all the more when the cut went to the edge between its
        roof and its side. Along the near vehicle's length (``span``, in
        ``s``), columns where the far part ends within ``slack``
        (``_HEIGHT_SLACK`` of the class height) above the predicted top
        ``top_r`` are such a band
        when they run longer than ``_BAND_MIN_CARS`` car lengths (a far car
        whose roof shows above the near vehicle is shorter); the far pixels up
        to the band's top (the ``_BAND_TOP_PCT`` percentile of where its columns end) then
        go to the near part.
        """
        b_lo, b_hi = span
        in_span = far & (s >= b_lo) & (s <= b_hi)
        if not in_span.any():
            return near_part, far
        bins = np.floor(s[in_span] - b_lo).astype(int)
        top = np.full(int(bins.max()) + 1, -np.inf)
        np.maximum.at(top, bins, r[in_span])
        present = np.isfinite(top)
        thin = present & (top <= top_r + slack)
        if thin.sum() < _BAND_MIN_CARS * VEHICLE_DIMS_M["car"][0] * ppm:
            return near_part, far
        band_top = float(np.percentile(top[thin], _BAND_TOP_PCT))
        move = far & (s >= b_lo) & (s <= b_hi) & (r <= band_top + 1.0)
        return near_part | move, far & ~move

    def fits_one(self, pts: np.ndarray, max_length_m: float = MAX_VEHICLE_LENGTH_M) -> bool:
        """Whether a blob fits in the silhouette of one vehicle as long as it is.

        Its extent across the (usual) heading in the picture is at most
        ``_FIT_SLACK`` times that of a cuboid of the class its length gives,
        and it is no longer than the silhouette of a truck ``max_length_m``
        long; holes (a side taken for shadow, a roof of the road's colour)
        do not matter.
        """
        fp = self.footprint(pts)[0]
        t, n, _, ppm = self.image_axes(fp)
        s, r = pts @ t, pts @ n
        extent = float(np.ptp(s)) + 1.0
        # Along the heading the picture adds the lean of the roof and sides: the
        # longest vehicle's silhouette, not its length, is the limit.
        longest = self.cuboid_px(fp.centre, fp.heading, (max_length_m, *VEHICLE_DIMS_M["truck"][1:])) @ t
        if extent > float(np.ptp(longest)):
            return False
        length = min(extent / ppm, max_length_m)
        predicted, _ = self._extent(fp.centre, fp.heading, _sized(length), n)
        return float(np.ptp(r)) + 1.0 <= _FIT_SLACK * predicted

    def looks_tall(self, pts: np.ndarray, fp: Footprint) -> bool:
        """Whether a long blob stands as tall as a truck rather than a row of cars.

        Its extent across the heading in the picture is compared with the
        silhouettes of a car and of a truck as long as the blob: nearer the
        truck's, it is one tall vehicle; nearer the car's, vehicles nose to
        tail.
        """
        t, n, _, ppm = self.image_axes(fp)
        r = pts @ n
        length = (float(np.ptp(pts @ t)) + 1.0) / ppm
        car = VEHICLE_DIMS_M["car"]
        truck = VEHICLE_DIMS_M["truck"]
        low, _ = self._extent(fp.centre, fp.heading, (length, car[1], car[2]), n)
        high, _ = self._extent(fp.centre, fp.heading, (length, truck[1], truck[2]), n)
        return float(np.ptp(r)) + 1.0 > 0.5 * (low + high)

    def silhouette_area(self, centre: np.ndarray, heading: np.ndarray, dims: tuple[float, float, float]) -> float:
        """Area (px²) of the silhouette of a cuboid standing on ``centre``."""
        hull = cv2.convexHull(self.cuboid_px(centre, heading, dims).astype(np.float32))
        return float(cv2.contourArea(hull))

    def _extent(
        self, centre: np.ndarray, heading: np.ndarray, dims: tuple[float, float, float], n: np.ndarray
    ) -> tuple[float, float]:
        """Extents along image direction ``n`` (px) of a cuboid's silhouette and of its footprint."""
        corners = self.cuboid_px(centre, heading, dims)
        rc = corners @ n
        ground = corners[:4] @ n
        return float(rc.max() - rc.min()), float(ground.max() - ground.min())


def _sized(length_m: float) -> tuple[float, float, float]:
    """Class-typical (length, width, height) of a vehicle ``length_m`` long, with that length."""
    dims = class_dims(length_m)
    return (min(max(length_m, _MIN_LENGTH_M), _MAX_CLASS_LENGTH * dims[0]), dims[1], dims[2])


def _line_colours(pts: np.ndarray, r: np.ndarray, frame: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """The blob's lines across ``r`` (whole pixels from ``r.min()``): that origin, pixels per line and colour sums (nb, 3)."""
    r0 = float(r.min())
    bins = np.floor(r - r0).astype(int)
    nb = int(bins.max()) + 1
    colours = frame[pts[:, 1], pts[:, 0]].astype(np.float64)
    counts = np.bincount(bins, minlength=nb)
    sums = np.stack([np.bincount(bins, colours[:, c], minlength=nb) for c in range(3)], 1)
    return r0, counts, sums


def _jumps(values: np.ndarray) -> np.ndarray:
    """Per line, the largest change of any channel between the lines ``_JUMP_STEP`` before and after (0 at the ends)."""
    jump = np.zeros(len(values))
    jump[_JUMP_STEP:-_JUMP_STEP] = np.abs(values[2 * _JUMP_STEP :] - values[: -2 * _JUMP_STEP]).max(axis=1)
    return jump


def _hue_edge(pts: np.ndarray, r: np.ndarray, frame: np.ndarray, lo: float, hi: float) -> float | None:
    """Place in ``[lo, hi)`` (along ``r``) of the sharpest change of the blob's mean hue, if any.

    The hue is the chromaticity (each channel's share of the sum) of the
    mean colour of each line across ``r``: a vehicle's roof and its own
    shaded sides share it, two vehicles of different colours do not.
    """
    r0, counts, sums = _line_colours(pts, r, frame)
    nb = len(counts)
    a, b = max(int(math.ceil(lo - r0)), _JUMP_STEP), min(int(math.ceil(hi - r0)) - 1, nb - 1 - _JUMP_STEP)
    if b < a or (counts[max(a - _JUMP_STEP, 0) : b + _JUMP_STEP + 1] == 0).any():
        return None
    jump = _jumps(sums / np.maximum(sums.sum(axis=1, keepdims=True), 1e-9))
    i = a + int(np.argmax(jump[a : b + 1]))
    if jump[i] < _MIN_HUE_EDGE:
        return None
    return r0 + i


def _unseen_side(near_pts: np.ndarray, t: np.ndarray, n: np.ndarray, road_side: float, fg: np.ndarray) -> np.ndarray:
    """Pixels between a vehicle's lowest pixels and ``road_side`` (along ``n``), across its extent along ``t``.

    Only where the vehicle's part ends on road (background in ``fg`` just
    beyond its lowest pixels, in at least ``_ROAD_BELOW`` of its columns): a
    part that ends on a nearer vehicle is hidden there, not road-coloured.
    """
    none = near_pts[:0]
    s, r = near_pts @ t, near_pts @ n
    s_lo, s_hi = np.percentile(s, [_LOW_PCT, _HIGH_PCT])
    r_low = float(r.min())
    if r_low <= road_side + 1.0:
        return none
    bins = np.floor(s - s.min()).astype(int)
    lowest = np.full(int(bins.max()) + 1, np.inf)
    np.minimum.at(lowest, bins, r)
    cols = np.flatnonzero(np.isfinite(lowest))
    below = np.rint((cols + s.min())[:, None] * t + (lowest[cols] - _EDGE_PX)[:, None] * n).astype(int)
    h, w = fg.shape[:2]
    inside = (below[:, 0] >= 0) & (below[:, 0] < w) & (below[:, 1] >= 0) & (below[:, 1] < h)
    if not inside.all() or (fg[below[:, 1], below[:, 0]] == 0).mean() < _ROAD_BELOW:
        return none
    # The rows of the parallelogram s in [s_lo, s_hi], r in [road_side, r_low), in whole pixels.
    corners = np.array([[a * t + b * n for a in (s_lo, s_hi) for b in (road_side, r_low)]]).reshape(-1, 2)
    x0, y0 = np.floor(corners.min(axis=0)).astype(int)
    x1, y1 = np.ceil(corners.max(axis=0)).astype(int)
    xs, ys = np.meshgrid(np.arange(x0, x1 + 1), np.arange(y0, y1 + 1))
    cand = np.stack([xs.ravel(), ys.ravel()], axis=1)
    cs, cr = cand @ t, cand @ n
    keep = (cs >= s_lo) & (cs <= s_hi) & (cr >= road_side) & (cr < r_low)
    return cand[keep].astype(near_pts.dtype)


def _colour_edge(
    pts: np.ndarray, r: np.ndarray, frame: np.ndarray, lo: float, hi: float, expected: float
) -> float | None:
    """Place in ``[lo, hi]`` (along ``r``) of the sharpest change of the blob's mean colour, if any.

    Changes are weighted down with their distance from ``expected`` (by
    ``_END_DISCOUNT`` at the window's ends), so that the edge between a roof and its own side
    near one end loses to the edge between two vehicles at the middle.
    """
    r0, counts, mean = _line_colours(pts, r, frame)
    nb = len(counts)
    if nb < _MIN_EDGE_LINES:
        return None
    ok = counts > 0
    mean[ok] /= counts[ok, None]
    if not ok.all():
        idx = np.flatnonzero(ok)
        for c in range(3):
            mean[:, c] = np.interp(np.arange(nb), idx, mean[idx, c])
    jump = _jumps(mean)
    a, b = int(math.ceil(lo - r0)), int(math.floor(hi - r0))
    a, b = max(a, _JUMP_STEP), min(b, nb - 1 - _JUMP_STEP)
    if b < a:
        return None
    places = np.arange(a, b + 1)
    half = max(expected - lo, hi - expected, 1.0)
    score = jump[a : b + 1] * (1.0 - _END_DISCOUNT * ((r0 + places - expected) / half) ** 2)
    i = a + int(np.argmax(score))
    if jump[i] < _MIN_EDGE:
        return None
    return r0 + i
