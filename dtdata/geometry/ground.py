"""Where a vehicle touches the road: camera geometry and the footprint centre.

A box around a vehicle is not a box around its footprint. Seen obliquely,
the box's lower edge is the near side of the vehicle and its upper part is
the roof, which the ground homography maps far beyond the vehicle; seen
straight down, the roof sits farther from the nadir than the footprint.
This module recovers the reference camera from the GCP homography and
places each vehicle's footprint centre so that a box of the vehicle's size
(class-typical length, width and height, refined from the observed box),
turned to its heading and seen by that camera, has the observed image box.

Camera geometry: the GCP homography ``G`` (ground to undistorted pixels)
equals ``K [r1 r2 t]`` up to scale. With the principal point at the image
centre (or the recipe's ``camera``) only the focal length is unknown: it
comes from the recipe's ``camera``, else from the recipe's ``pitch``, else
from the recipe's ``altitude``, else (oblique views) from ``r1 . r2 = 0``
and ``|r1| = |r2|``. :func:`camera_height_from_gcps` gives that last,
altitude-free estimate so the report can check the altitude against it.

Example:
    >>> import numpy as np
    >>> from dtdata.geometry.calibrate import fit_homography
    >>> from dtdata.synth.camera import Camera
    >>> cam = Camera.from_pose((1280, 720), (0.0, -30.0, 40.0), pitch=55.0)
    >>> px = np.array([[100, 300], [1200, 300], [1200, 700], [100, 700], [640, 500.0]])
    >>> cal = fit_homography(px, cam.image_to_ground(px))
    >>> geo = camera_from_calibration(cal, (1280, 720), view="oblique", altitude=40.0)
    >>> round(geo.height_m, 2), round(geo.pitch_deg, 2)
    (40.0, 55.0)
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from dtdata.geometry.calibrate import Calibration
from dtdata.geometry.lens import Lens
from dtdata.vehicles import VEHICLE_DIMS_M

__all__ = [
    "CameraGeometry",
    "camera_from_calibration",
    "camera_height_from_gcps",
    "cuboid_boxes",
    "FootprintFits",
    "footprint_candidates",
    "footprint_centres",
    "fit_class",
    "refit_without_edge",
    "reference_projection",
]

# Prior standard deviations of (length as a share, width m, height m) and
# of an observed box edge in pixels.
_PRIOR_SD = (0.2, 0.15, 0.2)
_EDGE_SD_PX = 1.0
# Misfit added to a fit that leaves a box edge out: one edge off by 2 px.
_DROP_PENALTY = 4.0
# Classes whose priors are tried against a track's class by size (its neighbours in size),
# and the most one box's misfit counts towards a class (one edge off by 5 px).
_RIVAL_CLASSES = {"car": ("van",), "van": ("car", "truck"), "truck": ("van",)}
_CLASS_COST_CAP = 25.0


@dataclass(frozen=True, eq=False)
class CameraGeometry:
    """The reference camera recovered from the ground calibration.

    Attributes:
        K: 3x3 intrinsics (undistorted pixels).
        R: 3x3 world-to-camera rotation (may be a reflection when the GCPs
            are mirrored; projection is still right).
        t: World-to-camera translation, ``X_cam = R (X - origin) + t``.
        origin: Ground point (x, y) of the calibration's fit
            (:attr:`dtdata.geometry.calibrate.Calibration.origin`): ``R`` and
            ``t`` are relative to it, so UTM-size coordinates keep their
            precision; points are given and returned in the user's frame.
    """

    K: np.ndarray
    R: np.ndarray
    t: np.ndarray
    origin: tuple[float, float] = (0.0, 0.0)

    @property
    def center(self) -> np.ndarray:
        """Camera centre in ground metres (z is the height above the road)."""
        c = -self.R.T @ self.t
        return c if self.origin == (0.0, 0.0) else c + np.array([self.origin[0], self.origin[1], 0.0])

    @property
    def height_m(self) -> float:
        """Height of the camera above the road plane, m."""
        return float(self.center[2])

    @property
    def pitch_deg(self) -> float:
        """Angle of the optical axis below the horizon, degrees (90 = straight down)."""
        axis = self.R[2]  # optical axis in world coordinates
        return float(math.degrees(math.asin(np.clip(-axis[2], -1.0, 1.0))))

    def project(self, points: np.ndarray) -> np.ndarray:
        """Undistorted pixels (..., 2) of ground-frame points (..., 3)."""
        p = np.asarray(points, float)
        if self.origin != (0.0, 0.0):
            p = p - np.array([self.origin[0], self.origin[1], 0.0])
        cam = p @ self.R.T + self.t
        img = cam @ self.K.T
        return img[..., :2] / img[..., 2:3]


def _pose(
    G: np.ndarray, K: np.ndarray, seen: np.ndarray | None = None, origin: tuple[float, float] = (0.0, 0.0)
) -> CameraGeometry:
    """The camera of ground-to-pixel homography ``G``; ``seen`` is a ground point in view (the GCPs' centre)."""
    M = np.linalg.inv(K) @ G
    lam = 2.0 / (np.linalg.norm(M[:, 0]) + np.linalg.norm(M[:, 1]))
    # The GCPs lie in front of the camera (the ground origin need not: it may
    # be anywhere, behind the drone or kilometres away).
    ahead = M[2, 2] if seen is None else float(M[2] @ np.array([seen[0], seen[1], 1.0]))
    if ahead * lam < 0:
        lam = -lam
    r1, r2, t = M[:, 0] * lam, M[:, 1] * lam, M[:, 2] * lam
    r3 = np.cross(r1, r2)
    U, _, Vt = np.linalg.svd(np.c_[r1, r2, r3])
    R = U @ Vt
    geo = CameraGeometry(K, R, t, origin)
    if geo.center[2] < 0:
        # A mirrored ground frame: keep the projection, put the camera above the road.
        R = R @ np.diag([1.0, 1.0, -1.0])
        geo = CameraGeometry(K, R, t, origin)
    return geo


def _ground_to_pixels(cal: Calibration) -> tuple[np.ndarray, np.ndarray]:
    """The homography from ground (relative to the fit's origin) to undistorted pixels, and the GCPs' centre there."""
    G = np.linalg.inv(cal.local_H)
    return G / G[2, 2], cal.local_world.mean(axis=0)


def _intrinsics(f: float, cx: float, cy: float) -> np.ndarray:
    return np.array([[f, 0.0, cx], [0.0, f, cy], [0.0, 0.0, 1.0]])


def _focal_from_orthogonality(G: np.ndarray, cx: float, cy: float) -> float | None:
    shift = np.array([[1.0, 0.0, -cx], [0.0, 1.0, -cy], [0.0, 0.0, 1.0]])
    g = shift @ G
    g = g / np.linalg.norm(g[:, :2])
    a = -(g[0, 0] * g[0, 1] + g[1, 0] * g[1, 1])
    b = g[2, 0] * g[2, 1]
    c = (g[0, 1] ** 2 + g[1, 1] ** 2) - (g[0, 0] ** 2 + g[1, 0] ** 2)
    d = g[2, 0] ** 2 - g[2, 1] ** 2
    # Least squares of f^2 * b = a and f^2 * d = c.
    den = b * b + d * d
    if den < 1e-18:
        return None
    f2 = (a * b + c * d) / den
    return math.sqrt(f2) if f2 > 0 else None


def camera_from_calibration(
    cal: Calibration,
    size: tuple[int, int],
    view: str,
    altitude: float | None = None,
    pitch: float | None = None,
) -> CameraGeometry:
    """Recover the reference camera from the ground homography.

    Args:
        cal: The ground calibration (its lens, when given, supplies K).
        size: Reference frame ``(width, height)``.
        view: ``top-down`` or ``oblique``.
        altitude: Camera height above the road in metres (recipe ``altitude``).
        pitch: Degrees below the horizon (recipe ``pitch``), if known.

    Returns:
        The camera geometry.
    """
    G, seen = _ground_to_pixels(cal)
    w, h = size
    if cal.lens is not None:
        return _pose(G, cal.lens.K, seen, cal.origin)
    cx, cy = (w - 1) / 2.0, (h - 1) / 2.0

    def geo(f: float) -> CameraGeometry:
        return _pose(G, _intrinsics(f, cx, cy), seen, cal.origin)

    from scipy.optimize import brentq  # scipy.optimize takes most of a second to import

    lo, hi = 0.1 * w, 50.0 * w
    if pitch is not None:
        target = min(pitch, 89.9)
        try:
            return geo(brentq(lambda f: geo(f).pitch_deg - target, lo, hi, xtol=1e-6))
        except ValueError:
            pass
    if altitude is not None and altitude > 0:
        # The altitude is steadier than the orthogonality constraints, which
        # GCP noise shakes by 10 % at 50 degrees and far more near 90.
        try:
            return geo(brentq(lambda f: geo(f).height_m - altitude, lo, hi, xtol=1e-6))
        except ValueError:
            pass
    if view != "top-down":
        f = _focal_from_orthogonality(G, cx, cy)
        if f is not None and lo < f < hi:
            return geo(f)
    # Last resort: an 83-degree diagonal field of view (a common drone camera).
    return geo(0.5 * math.hypot(w, h) / math.tan(math.radians(83.0) / 2.0))


def camera_height_from_gcps(cal: Calibration, size: tuple[int, int]) -> float | None:
    """Camera height (m) implied by the GCP homography alone (oblique views; None when undetermined).

    Uses the rotation's orthogonality with the principal point at the image
    centre (or the lens model's); near a straight-down view the constraints
    vanish and None is returned.
    """
    G, seen = _ground_to_pixels(cal)
    w, h = size
    if cal.lens is not None:
        return _pose(G, cal.lens.K, seen).height_m
    cx, cy = (w - 1) / 2.0, (h - 1) / 2.0
    f = _focal_from_orthogonality(G, cx, cy)
    if f is None or not 0.1 * w < f < 50.0 * w:
        return None
    geo = _pose(G, _intrinsics(f, cx, cy), seen)
    return geo.height_m if geo.pitch_deg < 75.0 else None


def cuboid_boxes(
    cam: CameraGeometry, xy: np.ndarray, heading_deg: np.ndarray, dims: np.ndarray
) -> np.ndarray:
    """Image boxes ``x1, y1, x2, y2`` (N, 4) of vehicle cuboids seen by ``cam``.

    Args:
        cam: The camera.
        xy: (N, 2) footprint centres, m.
        heading_deg: (N,) headings, degrees counter-clockwise from ground x.
        dims: (N, 3) length, width, height in m.
    """
    psi = np.radians(np.asarray(heading_deg, float))
    c, s = np.cos(psi)[:, None], np.sin(psi)[:, None]
    sx = np.array([1, 1, -1, -1, 1, 1, -1, -1], float) / 2
    sy = np.array([1, -1, -1, 1, 1, -1, -1, 1], float) / 2
    sz = np.array([0, 0, 0, 0, 1, 1, 1, 1], float)
    L, W, H = dims[:, 0:1], dims[:, 1:2], dims[:, 2:3]
    lx, ly = L * sx, W * sy
    X = xy[:, 0:1] + c * lx - s * ly
    Y = xy[:, 1:2] + s * lx + c * ly
    Z = H * sz
    px = cam.project(np.stack([X, Y, Z], axis=-1))
    return np.stack([px[..., 0].min(1), px[..., 1].min(1), px[..., 0].max(1), px[..., 1].max(1)], axis=1)


def footprint_centres(
    cam: CameraGeometry,
    boxes: np.ndarray,
    heading_deg: np.ndarray,
    prior_dims: np.ndarray,
    start_xy: np.ndarray,
    iterations: int = 8,
    prior_sd: tuple[float, float, float] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Footprint centres whose vehicle cuboids best explain the observed boxes.

    A damped Gauss-Newton fit per box of (x, y, length, width, height) to
    the four box edges, with the class-typical size as a prior. A detector
    sometimes misses one side of a vehicle (a side the colour of the road)
    or adds a shadow or a neighbour's piece to it, so the fit is also made
    without the top and without the bottom edge
    (:func:`footprint_candidates`); a variant without an edge wins when
    leaving that edge out lowers the misfit by more than a fixed penalty
    (one edge off by 2 px). The left and right edges are always kept:
    without one of them the position along a long vehicle rests on the
    length prior alone.

    Args:
        cam: The reference camera.
        boxes: (N, 4) observed boxes in undistorted reference pixels.
        heading_deg: (N,) vehicle headings in degrees.
        prior_dims: (N, 3) typical length, width, height (m).
        start_xy: (N, 2) starting ground positions (e.g. the box centre mapped).
        iterations: Gauss-Newton steps.
        prior_sd: Standard deviations of the size prior: length as a share
            of it, width and height in metres. Default (0.2, 0.15, 0.2), for
            a known class; wider to measure the size of an unknown one.

    Returns:
        (N, 2) footprint centres in metres and (N, 3) fitted sizes. A box
        that no fit explains (a camera that cannot see it, a NaN) keeps
        ``start_xy`` and ``prior_dims``; :attr:`FootprintFits.failed` of
        :func:`footprint_candidates` names those. Never raises on boxes,
        headings or cameras with NaN, inf or degenerate values.
    """
    fits = footprint_candidates(cam, boxes, heading_deg, prior_dims, start_xy, iterations, prior_sd)
    rows, best = np.arange(len(boxes)), fits.best
    return fits.xy[rows, best], fits.dims[rows, best]


@dataclass(frozen=True, eq=False)
class FootprintFits:
    """The footprint fits of each box: with all four edges, without the top, without the bottom.

    Attributes:
        xy: (N, 3, 2) footprint centres (m) of the three fits, in that order.
        dims: (N, 3, 3) fitted length, width, height (m).
        cost: (N, 3) misfit, with the penalty for a left-out edge included.
    """

    xy: np.ndarray
    dims: np.ndarray
    cost: np.ndarray

    @property
    def best(self) -> np.ndarray:
        """(N,) index of the fit of lowest misfit; of equal ones, all four edges first."""
        return np.argmin(self.cost, axis=1)

    @property
    def failed(self) -> np.ndarray:
        """(N,) True where no fit explained the box (infinite misfit); its fits keep the starting point."""
        return ~np.isfinite(self.cost).any(axis=1)


#: Box edge left out by each fit of :class:`FootprintFits` (index into x1, y1, x2, y2).
FIT_DROPS = (None, 1, 3)


def footprint_candidates(
    cam: CameraGeometry,
    boxes: np.ndarray,
    heading_deg: np.ndarray,
    prior_dims: np.ndarray,
    start_xy: np.ndarray,
    iterations: int = 8,
    prior_sd: tuple[float, float, float] | None = None,
) -> FootprintFits:
    """The three footprint fits of each box (:func:`footprint_centres` picks the lowest misfit).

    A box one edge of which is off (a strip of a neighbour joined below or
    above it, a side lost) is explained about equally well without its top
    and without its bottom edge, by positions about a vehicle's height
    apart on the ground: one box alone cannot tell which edge is off (the
    build decides with the boxes of neighbouring vehicles, see
    ``dtdata.pipeline``).
    """
    n = len(boxes)
    xy, dims, cost = np.zeros((n, 3, 2)), np.zeros((n, 3, 3)), np.zeros((n, 3))
    if n == 0:
        return FootprintFits(xy, dims, cost)
    for k, drop in enumerate(FIT_DROPS):
        theta, c = _fit(cam, boxes, heading_deg, prior_dims, start_xy, iterations, drop, prior_sd or _PRIOR_SD)
        xy[:, k], dims[:, k] = theta[:, :2], theta[:, 2:]
        cost[:, k] = c if drop is None else c + _DROP_PENALTY
    return FootprintFits(xy, dims, cost)


def fit_class(
    cam: CameraGeometry,
    boxes: np.ndarray,
    heading_deg: np.ndarray,
    start_xy: np.ndarray,
    by_size: str,
) -> tuple[str, FootprintFits]:
    """The class whose typical size best explains all boxes of one track, and its footprint fits.

    Size alone does not tell a long car from a short van, or a van from a
    short truck: their lengths overlap, and a van's extra 0.7 m of height
    moves an oblique box's footprint by about as much when the fit assumes
    a car's. Height shows in how the boxes change as the vehicle crosses the
    view, which one box cannot tell but the whole track can. The priors of
    ``by_size`` and of its neighbours in size are each fitted to every box
    (:func:`footprint_candidates`); the class of least total misfit of the
    fits with all four edges wins (a fit that leaves an edge out explains
    a box with any height, the left-out edge taking up the difference),
    each box counting for at most ``_CLASS_COST_CAP`` so that a few boxes
    with a neighbour joined do not decide.

    Args:
        cam, boxes, heading_deg, start_xy: As for :func:`footprint_candidates`.
        by_size: The class from the measured size (:func:`dtdata.vehicles.classify_size`).
    """
    best_cls, best_fits, best_cost = by_size, None, np.inf
    for cls in (by_size, *_RIVAL_CLASSES.get(by_size, ())):
        prior = np.tile(VEHICLE_DIMS_M[cls], (len(boxes), 1))
        fits = footprint_candidates(cam, boxes, heading_deg, prior, start_xy)
        cost = float(np.minimum(fits.cost[:, 0], _CLASS_COST_CAP).sum())
        if best_fits is None or cost < best_cost:
            best_cls, best_fits, best_cost = cls, fits, cost
    return best_cls, best_fits


def refit_without_edge(
    cam: CameraGeometry,
    boxes: np.ndarray,
    heading_deg: np.ndarray,
    dims: np.ndarray,
    start_xy: np.ndarray,
    drop: int,
    length_sd: float = 0.05,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Footprint fits of boxes without edge ``drop`` (0 to 3: x1, y1, x2, y2), for a vehicle of known size.

    Without a left or right edge the position along the vehicle rests on its
    length, so the length is held close to ``dims`` (standard deviation
    ``length_sd`` as a share of it).

    Returns:
        (N, 2) footprint centres, (N, 3) fitted sizes and (N,) misfits.
    """
    sd = (length_sd, *_PRIOR_SD[1:])
    theta, cost = _fit(cam, boxes, heading_deg, dims, start_xy, 8, drop, sd)
    return theta[:, :2], theta[:, 2:], cost


def _fit(
    cam: CameraGeometry,
    boxes: np.ndarray,
    heading_deg: np.ndarray,
    prior_dims: np.ndarray,
    start_xy: np.ndarray,
    iterations: int,
    drop: int | None,
    prior_sd: tuple[float, float, float],
) -> tuple[np.ndarray, np.ndarray]:
    """One fit (optionally without box edge ``drop``): parameters (N, 5) and misfit (N,)."""
    n = len(boxes)
    obs = np.asarray(boxes, float)
    prior = np.asarray(prior_dims, float)
    heading_deg = np.asarray(heading_deg, float)
    sd = np.stack([prior[:, 0] * prior_sd[0], np.full(n, prior_sd[1]), np.full(n, prior_sd[2])], axis=1)
    theta = np.concatenate([np.asarray(start_xy, float), prior], axis=1)
    keep = np.ones(7, bool)
    if drop is not None:
        keep[drop] = False

    # The inputs for the parameters and their five shifted copies, stacked as the parameters are.
    stacked = {1: (heading_deg, obs, prior, sd)}
    stacked[6] = (np.tile(heading_deg, 6), np.tile(obs, (6, 1)), np.tile(prior, (6, 1)), np.tile(sd, (6, 1)))

    def residuals(th: np.ndarray) -> np.ndarray:
        # ``th`` holds one or six stacked copies of the N vehicles' parameters.
        head, o, p, s = stacked[len(th) // n]
        dims = np.maximum(th[:, 2:], 0.05)
        pred = cuboid_boxes(cam, th[:, :2], head, dims)
        return np.concatenate([(pred - o) / _EDGE_SD_PX, (th[:, 2:] - p) / s], axis=1)[:, keep]

    if n == 0:
        return theta, np.zeros(0)
    start = theta.copy()
    steps = np.full(5, 0.01)
    shifts = np.eye(5) * steps
    mu = 1e-3
    # A box the camera cannot explain (a point behind it, a degenerate
    # camera, a NaN in the input) makes NaN or inf residuals: such a box stops
    # taking steps and is reported as failed (infinite misfit, starting point).
    with np.errstate(all="ignore"):
        for _ in range(iterations):
            # The residuals and their forward differences, in one evaluation of all six.
            rr = residuals(np.concatenate([theta] + [theta + d for d in shifts])).reshape(6, n, -1)
            r = rr[0]
            J = np.stack([(rr[k + 1] - r) / steps[k] for k in range(5)], axis=2)
            JtJ = np.einsum("nik,nil->nkl", J, J) + mu * np.eye(5)
            Jtr = np.einsum("nik,ni->nk", J, r)
            ok = np.isfinite(JtJ).all(axis=(1, 2)) & np.isfinite(Jtr).all(axis=1)
            delta = _solve(JtJ, -Jtr, ok)
            # Keep steps sane (a bad start must not throw a vehicle across the road).
            delta[:, :2] = np.clip(delta[:, :2], -3.0, 3.0)
            theta = theta + delta
            theta[:, 2:] = np.maximum(theta[:, 2:], 0.05)
        cost = np.sum(residuals(theta) ** 2, axis=1)
    failed = ~(np.isfinite(cost) & np.isfinite(theta).all(axis=1))
    theta[failed] = start[failed]
    cost[failed] = np.inf
    return theta, cost


def _solve(A: np.ndarray, b: np.ndarray, ok: np.ndarray) -> np.ndarray:
    """Solutions (N, 5) of the damped normal equations; zero where ``ok`` is False or a system is singular."""
    out = np.zeros_like(b)
    if not ok.any():
        return out
    try:
        out[ok] = np.linalg.solve(A[ok], b[ok][..., None])[..., 0]
    except np.linalg.LinAlgError:
        for i in np.flatnonzero(ok):
            try:
                out[i] = np.linalg.solve(A[i], b[i])
            except np.linalg.LinAlgError:
                out[i] = 0.0
    out[~np.isfinite(out).all(axis=1)] = 0.0
    return out



def reference_projection(camera: CameraGeometry, lens: Lens | None = None) -> Callable[[np.ndarray], np.ndarray]:
    """Reference pixels (N, 2) of ground points (N, 3) in metres (z up), seen by ``camera``.

    With a lens model the undistorted projection is distorted again, as the
    reference frame's pixels are.
    """

    def project(points: np.ndarray) -> np.ndarray:
        px = camera.project(np.asarray(points, np.float64).reshape(-1, 3))
        return px if lens is None else lens.distort(px)

    return project
