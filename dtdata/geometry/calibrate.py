"""Ground calibration: the homography from reference-frame pixels to metres.

Ground control points (GCPs) link pixels of the flight's reference frame to
positions on the road plane. Four points give an exact homography, more give
a least-squares fit; per-GCP residuals and their RMS say how well the points
agree with one plane.

Example:
    >>> import numpy as np
    >>> px = [(0, 0), (100, 0), (100, 50), (0, 50)]
    >>> m = [(0, 0), (10, 0), (10, -5), (0, -5)]
    >>> cal = fit_homography(px, m)
    >>> np.round(cal.to_ground([[50, 25]]), 6).tolist()
    [[5.0, -2.5]]
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from dtdata.errors import CalibrationError
from dtdata.geometry.lens import Lens

__all__ = [
    "Calibration",
    "fit_homography",
    "gcp_geometry_problems",
    "box_anchor",
    "parallax_scale",
]


# Points closer than this (pixels or metres) count as the same point.
_SAME_POINT = 1e-6
# Smallest singular value / largest of the centred point cloud below which
# points count as lying on one line.
_COLLINEAR = 1e-3
#: GCP world coordinates whose centroid lies farther than this (m) from the
#: origin (UTM-size eastings and northings) are fitted about their centroid:
#: a homography fitted to coordinates of millions of metres loses centimetres
#: (OpenCV's fit and the camera recovery work in those numbers). Nearer
#: frames are fitted as given, so their results stay bit for bit the same.
RECENTRE_BEYOND_M = 10_000.0
# Condition number above which a fitted homography counts as singular (it
# maps the plane onto a line and cannot be inverted).
_SINGULAR = 1e14


@dataclass(frozen=True)
class Calibration:
    """A fitted pixel-to-ground homography and how well the GCPs agree with it.

    Attributes:
        H: 3x3 homography mapping reference pixels (u, v, 1) to metres (x, y, 1);
            with a lens model, undistorted (ideal pinhole) reference pixels.
        pixels: GCP pixel coordinates as given (reference frame), shape (N, 2).
        world: GCP ground coordinates in metres, shape (N, 2).
        residuals_m: Distance between each GCP's projected pixel and its
            ground position, in metres, shape (N,).
        lens: Optional lens model; image points are undistorted before ``H``.
        origin: Ground point (m, the user's frame) about which the fit was
            made: the GCPs' centroid for world coordinates beyond
            :data:`RECENTRE_BEYOND_M`, else ``(0, 0)``. Every method takes
            and returns the user's frame; :attr:`local_H` maps to
            ``world - origin``.
        H_local: The homography as fitted, to ``world - origin`` (None when
            not recentred: ``H`` itself).
    """

    H: np.ndarray
    pixels: np.ndarray
    world: np.ndarray
    residuals_m: np.ndarray
    lens: Lens | None = None
    origin: tuple[float, float] = (0.0, 0.0)
    H_local: np.ndarray | None = None

    @property
    def recentred(self) -> bool:
        """True when the fit was made about :attr:`origin` rather than the user's origin."""
        return self.origin != (0.0, 0.0)

    @property
    def local_H(self) -> np.ndarray:
        """The homography to ground metres relative to :attr:`origin` (``H`` itself when not recentred)."""
        if self.H_local is not None:
            return self.H_local
        if not self.recentred:
            return self.H
        return _translate(-self.origin[0], -self.origin[1]) @ self.H

    @property
    def local_world(self) -> np.ndarray:
        """GCP ground positions relative to :attr:`origin`, (N, 2)."""
        return self.world - np.asarray(self.origin) if self.recentred else self.world

    @property
    def rmse_m(self) -> float:
        """Root mean square of the GCP residuals in metres."""
        return float(np.sqrt(np.mean(self.residuals_m**2)))

    def undistort(self, points_px: np.ndarray | Sequence[Sequence[float]]) -> np.ndarray:
        """Reference pixels (N, 2) in the pixel space of ``H`` (undistorted with a lens)."""
        pts = np.asarray(points_px, dtype=np.float64).reshape(-1, 2)
        return pts if self.lens is None else self.lens.undistort(pts)

    def to_ground(self, points_px: np.ndarray | Sequence[Sequence[float]]) -> np.ndarray:
        """Map reference pixels (N, 2) to ground metres (N, 2)."""
        pts = self.undistort(points_px).reshape(-1, 1, 2)
        if pts.size == 0:
            return np.zeros((0, 2))
        if self.recentred:
            return cv2.perspectiveTransform(pts, self.local_H).reshape(-1, 2) + np.asarray(self.origin)
        return cv2.perspectiveTransform(pts, self.H).reshape(-1, 2)

    def to_image(self, points_m: np.ndarray | Sequence[Sequence[float]]) -> np.ndarray:
        """Map ground metres (N, 2) to reference pixels (N, 2), distorted again with a lens."""
        pts = np.asarray(points_m, dtype=np.float64).reshape(-1, 1, 2)
        if pts.size == 0:
            return np.zeros((0, 2))
        if self.recentred:
            pts = pts - np.asarray(self.origin)
        px = cv2.perspectiveTransform(pts, np.linalg.inv(self.local_H)).reshape(-1, 2)
        return px if self.lens is None else self.lens.distort(px)

    def metres_per_pixel(self, at_px: Sequence[float]) -> float:
        """Local ground size of one reference pixel near ``at_px`` (mean of x and y)."""
        u, v = float(at_px[0]), float(at_px[1])
        g = self.to_ground([[u, v], [u + 1, v], [u, v + 1]])
        return float((np.linalg.norm(g[1] - g[0]) + np.linalg.norm(g[2] - g[0])) / 2)


def gcp_geometry_problems(
    pixels: Sequence[Sequence[float]], world: Sequence[Sequence[float]]
) -> list[tuple[str, str]]:
    """Find GCP sets that cannot define a homography.

    Returns a list of ``(field suffix, message)``: the suffix is like
    ``[2].world`` so callers can name the recipe field. Empty when usable.
    """
    px = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
    wd = np.asarray(world, dtype=np.float64).reshape(-1, 2)
    problems: list[tuple[str, str]] = []
    if len(px) < 4:
        return [("", f"expected at least 4 ground control points, got {len(px)}")]
    for name, pts in (("pixel", px), ("world", wd)):
        bad = np.flatnonzero(~np.isfinite(pts).all(axis=1))
        if len(bad):
            i = int(bad[0])
            problems.append((f"[{i}].{name}", f"{pts[i].tolist()} is not a pair of finite numbers; expected no NaN or inf"))
    if problems:
        return problems
    for name, pts in (("pixel", px), ("world", wd)):
        for i in range(len(pts)):
            for j in range(i):
                if np.linalg.norm(pts[i] - pts[j]) < _SAME_POINT:
                    problems.append(
                        (
                            f"[{i}].{name}",
                            f"repeats gcps[{j}].{name} {pts[j].tolist()}; "
                            "expected distinct points",
                        )
                    )
        centred = pts - pts.mean(axis=0)
        s = np.linalg.svd(centred, compute_uv=False)
        if s[0] == 0 or s[-1] / s[0] < _COLLINEAR:
            problems.append(
                ("", f"the {name} points lie on one line; expected points spread over an area")
            )
        elif len(pts) == 4:
            for k in range(4):
                tri = np.delete(pts, k, axis=0)
                a, b = tri[1] - tri[0], tri[2] - tri[0]
                area = abs(a[0] * b[1] - a[1] * b[0]) / 2
                scale = max(np.ptp(pts[:, 0]), np.ptp(pts[:, 1])) ** 2
                if area < _COLLINEAR * scale:
                    problems.append(
                        (
                            "",
                            f"three of the four {name} points lie on one line; "
                            "expected no three collinear (or more than four points)",
                        )
                    )
                    break
    return problems


def fit_homography(
    pixels: Sequence[Sequence[float]] | np.ndarray,
    world: Sequence[Sequence[float]] | np.ndarray,
    lens: Lens | None = None,
) -> Calibration:
    """Fit the pixel-to-ground homography from four or more GCPs.

    Args:
        pixels: (N, 2) reference-frame pixels.
        world: (N, 2) ground positions in metres.
        lens: Optional lens model: pixels are undistorted before the fit.

    Raises:
        CalibrationError: Too few, repeated or collinear points, or a fit
            that OpenCV cannot compute.
    """
    problems = gcp_geometry_problems(pixels, world)
    if problems:
        where, msg = problems[0]
        raise CalibrationError(f"gcps{where}: {msg}")
    given = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
    px = given if lens is None else lens.undistort(given)
    user = np.asarray(world, dtype=np.float64).reshape(-1, 2)
    centre = user.mean(axis=0)
    origin = (0.0, 0.0)
    if float(np.hypot(*centre)) > RECENTRE_BEYOND_M:
        origin = (float(centre[0]), float(centre[1]))
    wd = user - np.asarray(origin) if origin != (0.0, 0.0) else user
    if len(px) == 4:
        H = cv2.getPerspectiveTransform(px.astype(np.float32), wd.astype(np.float32))
        H = _refine_exact(H, px, wd)
    else:
        H, _ = cv2.findHomography(px, wd, 0)
    if H is None or not np.all(np.isfinite(H)) or np.linalg.cond(H) > _SINGULAR:
        raise CalibrationError("GCPs do not define a homography; check that pixels match world")
    proj = cv2.perspectiveTransform(px.reshape(-1, 1, 2), H).reshape(-1, 2)
    residuals = np.linalg.norm(proj - wd, axis=1)
    if origin == (0.0, 0.0):
        return Calibration(H=H, pixels=given, world=user, residuals_m=residuals, lens=lens)
    full = _translate(*origin) @ H
    return Calibration(
        H=full / full[2, 2], pixels=given, world=user, residuals_m=residuals, lens=lens, origin=origin, H_local=H
    )


def _translate(dx: float, dy: float) -> np.ndarray:
    """The 3x3 matrix that adds ``(dx, dy)`` to ground points."""
    return np.array([[1.0, 0.0, dx], [0.0, 1.0, dy], [0.0, 0.0, 1.0]])


def _refine_exact(H: np.ndarray, px: np.ndarray, wd: np.ndarray) -> np.ndarray:
    """Solve the 8x8 system of four correspondences in float64 (OpenCV uses float32 input)."""
    A, b = [], []
    for (u, v), (x, y) in zip(px, wd, strict=True):
        A.append([u, v, 1, 0, 0, 0, -u * x, -v * x])
        A.append([0, 0, 0, u, v, 1, -u * y, -v * y])
        b.extend([x, y])
    try:
        h = np.linalg.solve(np.array(A), np.array(b))
    except np.linalg.LinAlgError:
        return H
    return np.append(h, 1.0).reshape(3, 3)


def box_anchor(boxes_xyxy: np.ndarray, anchor: str, view: str) -> np.ndarray:
    """The image point of each box that sits on the road.

    Args:
        boxes_xyxy: (N, 4) boxes ``x1, y1, x2, y2`` in reference pixels.
        anchor: ``center``, ``bottom-center`` or ``auto`` (centre for a
            top-down view, bottom centre for an oblique one). The recipe's
            height-aware ``footprint`` anchor (its ``auto``) is
            :func:`dtdata.geometry.ground.footprint_centres`, which starts from these.
        view: ``top-down`` or ``oblique``.

    Returns:
        (N, 2) anchor points in reference pixels.
    """
    b = np.asarray(boxes_xyxy, dtype=np.float64).reshape(-1, 4)
    if anchor == "auto":
        anchor = "center" if view == "top-down" else "bottom-center"
    u = (b[:, 0] + b[:, 2]) / 2
    if anchor == "center":
        v = (b[:, 1] + b[:, 3]) / 2
    elif anchor == "bottom-center":
        v = b[:, 3]
    else:
        raise ValueError(f"anchor: expected auto, center or bottom-center, got {anchor!r}")
    return np.stack([u, v], axis=1)


def top_down_footprint(
    boxes_xyxy: np.ndarray, nadir_px: Sequence[float], height_m: float, altitude_m: float
) -> np.ndarray:
    """Footprint boxes of cuboid vehicles seen straight down.

    From altitude ``H`` a vehicle of height ``h`` shows its roof scaled by
    ``k = H / (H - h)`` about the nadir, and the side facing the nadir
    between roof and footprint. Along each image axis the edge of the box
    nearer the nadir is therefore the footprint's own edge and the farther
    one the roof's (scaled by ``k``); when the vehicle straddles the nadir
    both edges are the roof's. Each edge is mapped back accordingly, which
    is exact for a cuboid, unlike scaling the box centre: that leaves an
    offset of ``L (k - 1) / 4`` away from the nadir (0.2 m for a 12 m truck
    at 50 m), whose sign flips as the vehicle passes under the drone.

    Args:
        boxes_xyxy: (N, 4) image boxes in reference pixels.
        nadir_px: The pixel straight below the camera (the principal point
            of a straight-down view).
        height_m: Vehicle height in metres (from its class).
        altitude_m: Camera height above the road in metres.

    Returns:
        (N, 4) footprint boxes ``x1, y1, x2, y2`` in reference pixels.

    Example:
        >>> top_down_footprint(np.array([[110.0, 0.0, 160.0, 10.0]]), (100.0, 0.0), 5.0, 50.0).round(1)
        array([[110.,   0., 154.,   9.]])
    """
    if not 0 <= height_m < altitude_m:
        raise ValueError(f"height {height_m} m must be below the altitude {altitude_m} m")
    k = altitude_m / (altitude_m - height_m)
    n = np.tile(np.asarray(nadir_px, dtype=np.float64).reshape(2), 2)
    e = np.asarray(boxes_xyxy, dtype=np.float64).reshape(-1, 4) - n
    lo = np.where(e[:, :2] < 0, e[:, :2] / k, e[:, :2])
    hi = np.where(e[:, 2:] > 0, e[:, 2:] / k, e[:, 2:])
    return np.concatenate([lo, hi], axis=1) + n


def parallax_scale(height_m: float, altitude_m: float) -> float:
    """Scale about the nadir that moves a straight-down box centre onto its footprint.

    Seen straight down from altitude ``H``, a vehicle of height ``h`` shows
    its roof farther from the nadir than its footprint: the roof's offset is
    ``H / (H - h)`` times the footprint's. The centre of the box around
    both sits at the mean of the two scales, so offsets from the nadir are
    multiplied by ``2 (H - h) / (2H - h)`` to land on the footprint centre.
    Without this, speeds come out ``h / (2 (H - h))`` too high: 1.5 % for a
    car and 3.6 % for a truck at 50 m.

    Example:
        >>> round(parallax_scale(1.5, 50.0), 5)
        0.98477
    """
    if not 0 <= height_m < altitude_m:
        raise ValueError(f"height {height_m} m must be below the altitude {altitude_m} m")
    return 2 * (altitude_m - height_m) / (2 * altitude_m - height_m)
