"""Ground control points from an orthophoto: read and write GeoTIFFs, match a reference frame to one.

An orthophoto is a north-up picture of the ground with a georeference: the
map position of every pixel (:class:`Orthophoto`, ``to_map`` an affine map
from pixel centres, OpenCV convention, to map coordinates). GeoTIFFs are
read and written with tifffile (ModelPixelScale and ModelTiepoint, or
ModelTransformation; PixelIsArea or PixelIsPoint).

:func:`match_orthophoto` finds the flight's reference frame in the
orthophoto: SIFT features, Lowe's ratio test, and a MAGSAC homography
between the two pictures; the inliers, spread over the frame, become GCPs
(reference pixel, map position). Features off the ground plane (roofs,
trees, vehicles) do not fit the homography and drop out as outliers. Too
few inliers, or inliers bunched in one corner, are refused with the
figures.

Example:
    >>> ortho = read_orthophoto("site.tif")  # doctest: +SKIP
    >>> result = match_orthophoto(reference_bgr, ortho)  # doctest: +SKIP
    >>> len(result.gcps), result.rmse_m  # doctest: +SKIP
    (24, 0.03)
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from dtdata.errors import InputError, MissingDependencyError

__all__ = ["Orthophoto", "OrthoMatch", "read_orthophoto", "write_orthophoto", "match_orthophoto"]

# GeoTIFF tags and keys (GeoTIFF 1.1, OGC 19-008r4).
_PIXEL_SCALE = 33550
_TIEPOINT = 33922
_TRANSFORMATION = 34264
_GEOKEYS = 34735
_MODEL_TYPE = 1024  # 1 projected, 2 geographic
_RASTER_TYPE = 1025  # 1 PixelIsArea, 2 PixelIsPoint
_PROJECTED_CRS = 3072
_GEOGRAPHIC_CRS = 2048
_USER_DEFINED = 32767

#: Metres of a degree of latitude (mean; for pixel sizes in messages and figures).
_METRES_PER_DEGREE = 111_320.0
#: Lowe's ratio for a SIFT match to count.
RATIO = 0.75
#: MAGSAC threshold, in orthophoto pixels.
RANSAC_PX = 3.0


@dataclass(frozen=True)
class Orthophoto:
    """A north-up picture of the ground and its georeference.

    Attributes:
        image: BGR uint8 (height, width, 3).
        to_map: (2, 3) affine map from a pixel centre ``(c, r)`` to map ``(x, y)``.
        epsg: The map's EPSG code; None for a local or unstated frame.
        geographic: The map coordinates are longitude and latitude (degrees).
        path: The file it was read from.
    """

    image: np.ndarray
    to_map: np.ndarray
    epsg: int | None = None
    geographic: bool = False
    path: Path | None = None

    @property
    def metres_per_px(self) -> float:
        """Mean size of a pixel in metres (for a longitude/latitude map, at the picture's centre)."""
        a = self.to_map
        size = float(np.sqrt(abs(a[0, 0] * a[1, 1] - a[0, 1] * a[1, 0])))
        if not self.geographic:
            return size
        h, w = self.image.shape[:2]
        lat = float(self.map_of([[(w - 1) / 2, (h - 1) / 2]])[0, 1])
        return size * _METRES_PER_DEGREE * float(np.sqrt(np.cos(np.radians(lat))))

    def map_of(self, px: np.ndarray) -> np.ndarray:
        """Map coordinates of (N, 2) pixel centres."""
        p = np.asarray(px, np.float64).reshape(-1, 2)
        return p @ self.to_map[:, :2].T + self.to_map[:, 2]


@dataclass(frozen=True)
class OrthoMatch:
    """The reference frame matched to an orthophoto.

    Attributes:
        gcps: (pixel, map position) pairs, spread over the frame.
        homography: (3, 3) reference pixel to orthophoto pixel.
        matches: Matches that passed the ratio test.
        inliers: Matches that fit the homography.
        rmse_m: RMS distance, in metres, between each inlier's orthophoto
            position and where the homography puts it.
        coverage: Share of the reference frame's area inside the inliers' convex hull.
    """

    gcps: list[tuple[tuple[float, float], tuple[float, float]]]
    homography: np.ndarray
    matches: int
    inliers: int
    rmse_m: float
    coverage: float

    def report(self) -> dict:
        """The figures, for a report or a manifest."""
        return {
            "matches": self.matches, "inliers": self.inliers, "rmseM": round(self.rmse_m, 4),
            "coverage": round(self.coverage, 3), "gcps": len(self.gcps),
        }  # fmt: skip


def _tifffile():  # noqa: ANN202
    try:
        import tifffile
    except ImportError:
        raise MissingDependencyError("orthophotos need tifffile; install it with: pip install tifffile") from None
    return tifffile


def _geokeys(values: tuple[int, ...] | None) -> dict[int, int]:
    if not values or len(values) < 4:
        return {}
    n = int(values[3])
    keys = {}
    for k in range(n):
        key, location, _count, value = values[4 + 4 * k : 8 + 4 * k]
        if location == 0:
            keys[int(key)] = int(value)
    return keys


def read_orthophoto(path: str | Path) -> Orthophoto:
    """Read a GeoTIFF orthophoto.

    Raises:
        InputError: The file is missing, not a TIFF, or has no georeference.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: orthophoto not found")
    tifffile = _tifffile()
    try:
        with tifffile.TiffFile(path) as tif:
            page = tif.pages[0]
            tags = {t.code: t.value for t in page.tags.values()}
            image = page.asarray()
    except Exception as exc:  # tifffile raises its own types for every kind of bad file
        raise InputError(f"{path}: not a readable TIFF ({str(exc).splitlines()[0][:200]}); expected a GeoTIFF orthophoto") from None
    keys = _geokeys(tags.get(_GEOKEYS))
    area = keys.get(_RASTER_TYPE, 1) == 1
    if _TRANSFORMATION in tags:
        m = np.asarray(tags[_TRANSFORMATION], np.float64).reshape(4, 4)
        a = np.array([[m[0, 0], m[0, 1], m[0, 3]], [m[1, 0], m[1, 1], m[1, 3]]])
    elif _PIXEL_SCALE in tags and _TIEPOINT in tags:
        sx, sy = (float(v) for v in tags[_PIXEL_SCALE][:2])
        i, j, _k, x, y = (float(v) for v in tags[_TIEPOINT][:5])
        a = np.array([[sx, 0.0, x - i * sx], [0.0, -sy, y + j * sy]])
    else:
        raise InputError(
            f"{path}: the TIFF has no georeference (no ModelPixelScale and ModelTiepoint, nor "
            "ModelTransformation); expected a GeoTIFF orthophoto"
        )
    if area:  # the georeference names the corner of pixel (0, 0); pixel centres lie half a pixel in
        a = a.copy()
        a[:, 2] += 0.5 * a[:, 0] + 0.5 * a[:, 1]
    if abs(np.linalg.det(a[:, :2])) <= 0:
        raise InputError(f"{path}: the georeference is degenerate (zero pixel size)")
    image = np.asarray(image)
    if image.ndim == 2:
        image = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    elif image.ndim == 3 and image.shape[2] >= 3:
        image = cv2.cvtColor(np.ascontiguousarray(image[..., :3]), cv2.COLOR_RGB2BGR)
    else:
        raise InputError(f"{path}: expected a grey or RGB picture, got an array of shape {image.shape}")
    if image.dtype != np.uint8:
        lo, hi = float(np.nanmin(image)), float(np.nanmax(image))
        image = np.clip((image - lo) * (255.0 / max(hi - lo, 1e-9)), 0, 255).astype(np.uint8)
    geographic = keys.get(_MODEL_TYPE) == 2
    epsg = keys.get(_GEOGRAPHIC_CRS if geographic else _PROJECTED_CRS)
    return Orthophoto(image, a, None if epsg in (None, _USER_DEFINED) else epsg, geographic, path)


def write_orthophoto(
    path: str | Path, image: np.ndarray, to_map: np.ndarray, epsg: int | None = None, geographic: bool = False
) -> Path:
    """Write a BGR picture as a GeoTIFF (PixelIsArea, pixel scale and tie point; north up).

    ``to_map`` maps pixel centres to map coordinates (longitude, latitude in
    degrees where ``geographic``, with ``epsg`` 4326 by default) and must be
    north-up (no rotation). The file is written whole or not at all.
    """
    tifffile = _tifffile()
    a = np.asarray(to_map, np.float64)
    if abs(a[0, 1]) > 1e-12 or abs(a[1, 0]) > 1e-12 or a[0, 0] <= 0 or a[1, 1] >= 0:
        raise ValueError("write_orthophoto: expected a north-up georeference (x right, y up, no rotation)")
    sx, sy = a[0, 0], -a[1, 1]
    corner_x, corner_y = a[0, 2] - 0.5 * sx, a[1, 2] + 0.5 * sy
    if geographic:
        keys = [1, 1, 0, 3, _MODEL_TYPE, 0, 1, 2, _RASTER_TYPE, 0, 1, 1, _GEOGRAPHIC_CRS, 0, 1, epsg or 4326]
    else:
        keys = [1, 1, 0, 3, _MODEL_TYPE, 0, 1, 1, _RASTER_TYPE, 0, 1, 1, _PROJECTED_CRS, 0, 1, epsg or _USER_DEFINED]
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp")
    tifffile.imwrite(
        tmp, cv2.cvtColor(image, cv2.COLOR_BGR2RGB), photometric="rgb",
        extratags=[
            (_PIXEL_SCALE, "d", 3, (sx, sy, 0.0), False),
            (_TIEPOINT, "d", 6, (0.0, 0.0, 0.0, corner_x, corner_y, 0.0), False),
            (_GEOKEYS, "H", len(keys), tuple(keys), False),
        ],
    )  # fmt: skip
    tmp.replace(path)
    return path


def _grey(img: np.ndarray) -> np.ndarray:
    g = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY) if img.ndim == 3 else img
    # Contrast-limited equalisation: another time of day, another exposure.
    return cv2.createCLAHE(clipLimit=2.0, tileGridSize=(8, 8)).apply(g)


def match_orthophoto(
    reference: np.ndarray,
    ortho: Orthophoto,
    mask: np.ndarray | None = None,
    min_inliers: int = 30,
    min_coverage: float = 0.15,
    n_gcps: int = 24,
    features: int = 20000,
    max_pixels: float = 16e6,
) -> OrthoMatch:
    """Find the reference frame in the orthophoto and turn the matches into GCPs.

    An orthophoto of more than ``max_pixels`` pixels (a whole district at a
    few centimetres) is matched in two steps: a copy reduced to that size
    finds where the frame lies, and the part around it (the frame's
    outline, grown by a quarter each way, at full resolution or reduced to
    ``max_pixels``) gives the GCPs.

    Args:
        reference: The flight's reference frame, BGR.
        ortho: The orthophoto.
        mask: Optional uint8 mask of the reference frame where features count (the region of interest).
        min_inliers: Fewest matches on the homography to accept it.
        min_coverage: Smallest share of the frame the inliers' hull must cover.
        n_gcps: GCPs to pick, one per cell of a grid over the frame where it has inliers.
        features: SIFT features per picture at most.
        max_pixels: Largest orthophoto matched in one step.

    Raises:
        InputError: Too few inliers, or inliers in too small a part of the frame;
            the message gives the figures.
    """
    h_o, w_o = ortho.image.shape[:2]
    if h_o * w_o <= max_pixels:
        return _match(reference, ortho, mask, min_inliers, min_coverage, n_gcps, features)
    small, small_to_full = _reduced(ortho, max_pixels)
    coarse = _match(reference, small, mask, min_inliers, min_coverage, n_gcps, features)
    h, w = reference.shape[:2]
    corners = cv2.perspectiveTransform(np.float64([[0, 0], [w, 0], [w, h], [0, h]]).reshape(-1, 1, 2), coarse.homography)
    full = corners.reshape(-1, 2) @ small_to_full[:, :2].T + small_to_full[:, 2]
    lo, hi = full.min(0), full.max(0)
    grow = 0.25 * (hi - lo)
    x0, y0 = np.maximum(np.floor(lo - grow), 0).astype(int)
    x1, y1 = np.minimum(np.ceil(hi + grow), [w_o, h_o]).astype(int)
    shift = np.array([[1.0, 0.0, x0], [0.0, 1.0, y0]])
    part = Orthophoto(ortho.image[y0:y1, x0:x1], _compose(ortho.to_map, shift), ortho.epsg, ortho.geographic, ortho.path)
    if part.image.shape[0] * part.image.shape[1] > max_pixels:
        part, _ = _reduced(part, max_pixels)
    return _match(reference, part, mask, min_inliers, min_coverage, n_gcps, features)


def _reduced(ortho: Orthophoto, max_pixels: float) -> tuple[Orthophoto, np.ndarray]:
    """The orthophoto reduced to ``max_pixels``, and the affine map of its pixels to the original's."""
    h, w = ortho.image.shape[:2]
    f = float(np.sqrt(max_pixels / (h * w)))
    img = cv2.resize(ortho.image, (max(1, round(w * f)), max(1, round(h * f))), interpolation=cv2.INTER_AREA)
    sx, sy = img.shape[1] / w, img.shape[0] / h
    # Reduced pixel (c, r) is original pixel ((c + 0.5) / sx - 0.5, (r + 0.5) / sy - 0.5).
    to_full = np.array([[1 / sx, 0.0, 0.5 / sx - 0.5], [0.0, 1 / sy, 0.5 / sy - 0.5]])
    return Orthophoto(img, _compose(ortho.to_map, to_full), ortho.epsg, ortho.geographic, ortho.path), to_full


def _compose(to_map: np.ndarray, affine: np.ndarray) -> np.ndarray:
    """``to_map`` after ``affine`` (both 2x3)."""
    a = np.vstack([to_map, [0.0, 0.0, 1.0]]) @ np.vstack([affine, [0.0, 0.0, 1.0]])
    return a[:2]


def _match(
    reference: np.ndarray, ortho: Orthophoto, mask: np.ndarray | None, min_inliers: int,
    min_coverage: float, n_gcps: int, features: int,
) -> OrthoMatch:  # fmt: skip
    where = str(ortho.path) if ortho.path else "orthophoto"
    sift = cv2.SIFT_create(nfeatures=features)
    kr, dr = sift.detectAndCompute(_grey(reference), mask)
    ko, do = sift.detectAndCompute(_grey(ortho.image), None)
    if dr is None or do is None or len(kr) < 8 or len(ko) < 8:
        raise InputError(f"{where}: too few features to match (frame {len(kr)}, orthophoto {len(ko)})")
    pairs = cv2.BFMatcher(cv2.NORM_L2).knnMatch(dr, do, k=2)
    good = [m for m, *rest in pairs if rest and m.distance < RATIO * rest[0].distance]
    if len(good) < min_inliers:
        raise InputError(
            f"{where}: {len(good)} matches with the reference frame (expected at least {min_inliers}); "
            "the orthophoto does not show this site, or not this part of it"
        )
    src = np.float64([kr[m.queryIdx].pt for m in good])
    dst = np.float64([ko[m.trainIdx].pt for m in good])
    H, inl = cv2.findHomography(src, dst, cv2.USAC_MAGSAC, RANSAC_PX, maxIters=10000, confidence=0.9999)
    if H is None:
        raise InputError(f"{where}: no homography fits the {len(good)} matches; the orthophoto does not show this site")
    inl = inl.ravel().astype(bool)
    n_in = int(inl.sum())
    h, w = reference.shape[:2]
    hull_area = cv2.contourArea(cv2.convexHull(src[inl].astype(np.float32))) if n_in >= 3 else 0.0
    coverage = hull_area / float(w * h)
    proj = cv2.perspectiveTransform(src[inl].reshape(-1, 1, 2), H).reshape(-1, 2)
    err_px = np.hypot(*(proj - dst[inl]).T)
    rmse = float(np.sqrt(np.mean(err_px**2)) * ortho.metres_per_px) if n_in else float("nan")
    if n_in < min_inliers or coverage < min_coverage:
        raise InputError(
            f"{where}: the match is poor: {n_in} inliers of {len(good)} matches (expected at least {min_inliers}), "
            f"covering {coverage:.0%} of the frame (expected at least {min_coverage:.0%}); give gcps: instead"
        )
    # One GCP per grid cell that has inliers: the inlier nearest the homography there.
    cols = max(2, int(round(np.sqrt(n_gcps * w / h))))
    rows = max(2, int(np.ceil(n_gcps / cols)))
    cell = (np.minimum(src[inl, 0] * cols // w, cols - 1) * rows + np.minimum(src[inl, 1] * rows // h, rows - 1)).astype(int)
    order = np.lexsort((err_px, cell))
    first = order[np.r_[True, np.diff(cell[order]) != 0]]
    # Each GCP is one matched feature, at its own places in both pictures, so the calibration's
    # residuals and leave-one-out errors measure the match.
    ref_px = src[inl][first]
    world = ortho.map_of(dst[inl][first])
    gcps = [((float(p[0]), float(p[1])), (float(q[0]), float(q[1]))) for p, q in zip(ref_px, world, strict=True)]
    return OrthoMatch(gcps, H, len(good), n_in, rmse, coverage)
