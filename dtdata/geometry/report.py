"""The calibration report: how far each GCP is from the fitted ground plane.

For every flight the build writes ``calibration.json`` and ``calibration.png``
into the recording folder (``dtdata calibrate`` prints the same report
without a build). The report answers "which points, and how accurate is
it?":

* per GCP: its residual in metres (distance between where the homography
  puts its pixel and its given ground position) and its leave-one-out
  error (the same distance when the homography is fitted without that
  point: an honest estimate of the error at a point the fit has not seen);
* the share of the region of interest that the GCPs' convex hull spans
  (positions outside it are extrapolated);
* the conditioning of the fit (normalised DLT matrix, largest over second
  smallest singular value);
* warnings, each naming the flight and the GCP.

Example:
    >>> from dtdata.geometry.calibrate import fit_homography
    >>> px = [(100, 100), (1800, 100), (1800, 1000), (100, 1000), (900, 500)]
    >>> cal = fit_homography(px, [(u / 20, -v / 20) for u, v in px])
    >>> rep = calibration_report("f1", "flights[0]", cal, None, (1920, 1080))
    >>> rep["numGcps"], rep["method"], rep["looRmseM"] < 1e-6
    (5, 'least-squares', True)
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np

from dtdata.errors import CalibrationError, RecipeError
from dtdata.geometry.calibrate import RECENTRE_BEYOND_M, Calibration, fit_homography
from dtdata.geometry.gcps import mirrored
from dtdata.geometry.lens import Lens

if TYPE_CHECKING:
    from dtdata.recipe import Flight

__all__ = [
    "calibrate_flight",
    "default_max_rmse",
    "ransac_inliers",
    "MAX_CONDITION",
    "MIN_ROI_SPAN",
    "calibration_report",
    "check_gcps_in_frame",
    "conditioning",
    "leave_one_out_errors",
    "report_text",
    "roi_span",
    "write_report_png",
]

log = logging.getLogger(__name__)

#: Default ``calibration.max_rmse_m``: this many pixels of ground (the median
#: ground size of a pixel at the GCPs), and at least MIN_MAX_RMSE_M metres. GCPs
#: read off the reference frame are off by a pixel or two; a residual RMS of
#: ten pixels means a wrong point, a wrong frame or a bent one (lens
#: distortion), and every position built from it would be off as much.
MAX_RMSE_PX = 10.0
MIN_MAX_RMSE_M = 0.5

#: Below this share of the ROI spanned by the GCPs' hull, the report warns.
MIN_ROI_SPAN = 0.4
#: Above this condition number of the normalised fit, the report warns.
MAX_CONDITION = 50.0
#: A GCP is named as a likely blunder when leaving it out makes the other
#: GCPs' residual RMS this many times smaller than leaving out any other
#: (and its own leave-one-out error is over 0.5 m).
OUTLIER_FACTOR = 2.5


def _gcp_name(i: int, ids: Sequence[str | None] | None) -> str:
    gid = ids[i] if ids is not None and i < len(ids) else None
    return f"gcps[{i}]" + (f" (id {gid})" if gid is not None else "")


def check_gcps_in_frame(
    pixels: np.ndarray, size: tuple[int, int], where: str, ids: Sequence[str | None] | None = None
) -> None:
    """Refuse GCPs whose pixel lies outside the reference frame.

    The pixel is a value written in the recipe, wrong for this video: a
    recipe error (exit 2), found as soon as the video's size is known.

    Raises:
        RecipeError: Naming the flight and the GCP.
    """
    w, h = size
    for i, (u, v) in enumerate(np.asarray(pixels, float).reshape(-1, 2)):
        if not (0 <= u <= w - 1 and 0 <= v <= h - 1):
            raise RecipeError(
                f"{where}.{_gcp_name(i, ids)}.pixel: [{u:g}, {v:g}] is outside the {w}x{h} "
                "reference frame; expected pixel coordinates of the reference frame "
                "(read them with dtdata reference-frame)"
            )


def leave_one_out_errors(
    pixels: np.ndarray, world: np.ndarray, lens: Lens | None = None
) -> np.ndarray | None:
    """Per GCP, the ground error (m) of a homography fitted without it.

    Returns None with fewer than five GCPs (four points leave nothing to check).
    """
    out = _leave_one_out(pixels, world, lens)
    return None if out is None else out[0]


def _leave_one_out(
    pixels: np.ndarray, world: np.ndarray, lens: Lens | None
) -> tuple[np.ndarray, np.ndarray] | None:
    """Per GCP: error of the fit without it, and the residual RMS of the others in that fit."""
    px = np.asarray(pixels, float).reshape(-1, 2)
    wd = np.asarray(world, float).reshape(-1, 2)
    if len(px) < 5:
        return None
    err = np.full(len(px), np.nan)
    rest = np.full(len(px), np.nan)
    for i in range(len(px)):
        keep = np.arange(len(px)) != i
        try:
            cal = fit_homography(px[keep], wd[keep], lens)
        except CalibrationError:
            continue
        err[i] = float(np.linalg.norm(cal.to_ground(px[i : i + 1])[0] - wd[i]))
        rest[i] = cal.rmse_m
    return err, rest


def _normalise(p: np.ndarray) -> np.ndarray:
    c = p.mean(0)
    d = np.linalg.norm(p - c, axis=1).mean()
    return (p - c) * (np.sqrt(2) / d if d > 0 else 1.0)


def conditioning(pixels: np.ndarray, world: np.ndarray) -> float:
    """Condition number of the normalised DLT system (largest / second-smallest singular value).

    Well-spread GCPs give 3 to 10; points along a narrow band give 100 and
    more, and the fit then tilts freely across the band.
    """
    a = _normalise(np.asarray(pixels, float).reshape(-1, 2))
    b = _normalise(np.asarray(world, float).reshape(-1, 2))
    rows = []
    for (u, v), (x, y) in zip(a, b, strict=True):
        rows.append([u, v, 1, 0, 0, 0, -x * u, -x * v, -x])
        rows.append([0, 0, 0, u, v, 1, -y * u, -y * v, -y])
    s = np.linalg.svd(np.array(rows), compute_uv=False)
    return float(s[0] / s[-2]) if s[-2] > 0 else float("inf")


def _polygon_mask(poly: np.ndarray, size: tuple[int, int], scale: float) -> np.ndarray:
    w, h = size
    m = np.zeros((max(1, int(h * scale)), max(1, int(w * scale))), np.uint8)
    cv2.fillPoly(m, [np.round(np.asarray(poly) * scale).astype(np.int32)], 1)
    return m


def roi_span(
    pixels: np.ndarray, roi: Sequence[Sequence[float]] | None, size: tuple[int, int]
) -> float:
    """Share (0 to 1) of the ROI (or the whole frame) inside the GCPs' convex hull."""
    w, h = size
    scale = min(1.0, 800.0 / max(w, h))
    region = np.array(roi, float) if roi is not None else np.array([[0, 0], [w - 1, 0], [w - 1, h - 1], [0, h - 1]], float)
    hull = cv2.convexHull(np.asarray(pixels, np.float32).reshape(-1, 1, 2)).reshape(-1, 2)
    a = _polygon_mask(region, size, scale)
    b = _polygon_mask(hull, size, scale)
    area = int(a.sum())
    return float((a & b).sum()) / area if area else 0.0


def _inside(poly: Sequence[Sequence[float]], pts: np.ndarray) -> np.ndarray:
    c = np.asarray(poly, np.float32).reshape(-1, 1, 2)
    return np.array([cv2.pointPolygonTest(c, (float(u), float(v)), False) >= 0 for u, v in pts])


def calibration_report(
    flight_id: str,
    where: str,
    cal: Calibration,
    roi: Sequence[Sequence[float]] | None,
    size: tuple[int, int],
    ids: Sequence[str | None] | None = None,
    geo: dict[str, Any] | None = None,
    distances: list[dict[str, Any]] | None = None,
) -> dict[str, Any]:
    """The calibration report of one flight, as plain data (written as JSON).

    Args:
        flight_id: The flight's id.
        where: Its recipe location (``flights[0]``), used in warnings.
        cal: The fitted calibration (pixels undistorted if a lens model is given).
        roi: The region of interest in reference pixels, or None for the frame.
        size: Reference frame ``(width, height)``.
        ids: GCP ids (None where a GCP has none).
        geo: ``{"latOrigin", "lonOrigin", "proj"}`` when GCPs were latitude/longitude.
        distances: Measured distances and their residuals, when GCPs came from distances.

    Returns:
        A dict with per-GCP rows, summaries and ``warnings`` (list of text).
    """
    n = len(cal.pixels)
    both = _leave_one_out(cal.pixels, cal.world, cal.lens)
    loo, rest = (None, None) if both is None else both
    cond = conditioning(cal.undistort(cal.pixels), cal.world)
    span = roi_span(cal.pixels, roi, size)
    in_roi = _inside(roi, cal.pixels) if roi is not None else np.ones(n, bool)
    warnings: list[str] = []
    head = f"{where} ({flight_id})"
    if n == 4:
        warnings.append(
            f"{head}: four GCPs give an exact fit that hides their errors; "
            "add more to get residuals and leave-one-out errors"
        )
    if span < MIN_ROI_SPAN:
        warnings.append(
            f"{head}: the GCPs span {span:.0%} of the region of interest (expected at least "
            f"{MIN_ROI_SPAN:.0%}); positions outside their hull are extrapolated"
        )
    if cond > MAX_CONDITION:
        warnings.append(
            f"{head}: the GCPs are badly conditioned (condition number {cond:.0f}, expected under "
            f"{MAX_CONDITION:.0f}); they lie almost on one line: add points across the road"
        )
    if roi is not None and int(in_roi.sum()) < 4:
        outside = [_gcp_name(i, ids) for i in np.flatnonzero(~in_roi)]
        warnings.append(
            f"{head}: only {int(in_roi.sum())} GCPs lie inside the region of interest (expected at "
            f"least 4); outside it: {', '.join(outside)}"
        )
    if mirrored(cal.pixels, cal.world):
        warnings.append(
            f"{head}: the GCP world coordinates are a mirror image of the pixels (a left-handed "
            "ground frame); expected x and y of a right-handed frame with z up"
        )
    if loo is not None and rest is not None and np.isfinite(rest).sum() >= 2 and n >= 6:
        # The point whose removal lets the others agree far better than any
        # other removal does is a likely blunder (a wrong pixel or position).
        i = int(np.nanargmin(rest))
        others = float(np.nanmedian(np.delete(rest, i)))
        if loo[i] > 0.5 and rest[i] * OUTLIER_FACTOR < others:
            warnings.append(
                f"{head}: {_gcp_name(i, ids)} is {loo[i]:.2f} m off the plane of the others "
                f"(without it their RMS drops from {cal.rmse_m:.2f} m to {rest[i]:.2f} m); "
                "check its pixel and world position"
            )
    gcps = []
    for i in range(n):
        gcps.append(
            {
                "index": i,
                "id": None if ids is None else ids[i],
                "pixel": [round(float(x), 3) for x in cal.pixels[i]],
                "world": [round(float(x), 4) for x in cal.world[i]],
                "residualM": round(float(cal.residuals_m[i]), 4),
                "looErrorM": None if loo is None or not np.isfinite(loo[i]) else round(float(loo[i]), 4),
                "inRoi": bool(in_roi[i]),
            }
        )
    finite = loo[np.isfinite(loo)] if loo is not None else np.zeros(0)
    return {
        "flight": flight_id,
        "numGcps": n,
        "method": "exact" if n == 4 else "least-squares",
        "rmseM": round(cal.rmse_m, 4),
        "looRmseM": round(float(np.sqrt(np.mean(finite**2))), 4) if len(finite) else None,
        "looMaxM": round(float(finite.max()), 4) if len(finite) else None,
        "roiSpan": round(span, 4),
        "conditionNumber": round(cond, 2),
        "metresPerPixel": round(cal.metres_per_pixel(cal.pixels.mean(0)), 5),
        "homography": cal.H.tolist(),
        "fitOrigin": [float(cal.origin[0]), float(cal.origin[1])],
        "geo": geo,
        "distances": distances,
        "gcps": gcps,
        "warnings": warnings,
    }


def report_text(rep: dict[str, Any]) -> str:
    """The report as lines for a terminal."""
    loo = "n/a" if rep["looRmseM"] is None else f"{rep['looRmseM']:.3f} m"
    lines = [
        f"flight {rep['flight']}: {rep['numGcps']} GCPs, {rep['method']} fit",
        f"  residual RMS {rep['rmseM']:.3f} m, leave-one-out RMS {loo}, "
        f"ROI spanned {rep['roiSpan']:.0%}, condition number {rep['conditionNumber']:.1f}, "
        f"{rep['metresPerPixel'] * 100:.2f} cm/px at the GCPs' centre",
        "  gcp        pixel (u, v)          world (x, y) m        residual m   leave-one-out m",
    ]
    for g in rep["gcps"]:
        name = str(g["id"]) if g["id"] is not None else f"[{g['index']}]"
        lo = "-" if g["looErrorM"] is None else f"{g['looErrorM']:.3f}"
        lines.append(
            f"  {name:<10} ({g['pixel'][0]:8.1f}, {g['pixel'][1]:7.1f})   "
            f"({g['world'][0]:9.3f}, {g['world'][1]:9.3f})   {g['residualM']:10.3f}   {lo:>10}"
        )
    cam = rep.get("camera")
    if cam:
        from_gcps = "" if cam["heightFromGcpsM"] is None else f" (GCPs alone: {cam['heightFromGcpsM']:.1f} m)"
        lines.append(
            f"  camera: {cam['heightM']:.1f} m above the road{from_gcps}, pitch {cam['pitchDeg']:.1f} deg, "
            f"focal length {cam['focalPx']:.0f} px"
        )
    ortho = rep.get("georeference")
    if ortho and ortho.get("used"):
        lines.append(
            f"  GCPs from the orthophoto {Path(ortho['orthophoto']).name}: {ortho['inliers']} of {ortho['matches']} "
            f"feature matches on the ground plane, {ortho['rmseM']:.3f} m RMS, covering {ortho['coverage']:.0%} of the frame"
        )
    if rep.get("geo"):
        lines.append(
            f"  latitude/longitude GCPs; local origin {rep['geo']['latOrigin']:.7f}, "
            f"{rep['geo']['lonOrigin']:.7f}"
        )
    for d in rep.get("distances") or []:
        lines.append(f"  distance {d['between'][0]}-{d['between'][1]}: {d['m']:.3f} m, residual {d['residualM']:+.3f} m")
    for r in rep.get("rejected") or []:
        name = str(r["id"]) if r["id"] is not None else f"[{r['index']}]"
        lines.append(f"  left out by RANSAC: {name}, {r['residualM']:.3f} m off the fit")
    for w in rep["warnings"]:
        lines.append(f"  warning: {w}")
    return "\n".join(lines)


def write_report_png(
    path: Path,
    reference_bgr: np.ndarray,
    rep: dict[str, Any],
    cal: Calibration,
    roi: Sequence[Sequence[float]] | None,
    pixels_drawn: np.ndarray | None = None,
) -> None:
    """Draw the reference frame with the ROI, GCPs and their residual arrows.

    Each arrow starts at the GCP's pixel and points to where its given
    ground position lies in the image, scaled up so that 1 m of residual is
    drawn 100 px long (at the frame's own scale), and is labelled with the
    leave-one-out error.
    """
    img = reference_bgr.copy()
    h, w = img.shape[:2]
    k = max(1.0, w / 1280.0)
    thick = max(1, int(round(2 * k)))
    if roi is not None:
        cv2.polylines(img, [np.round(np.asarray(roi)).astype(np.int32)], True, (255, 200, 0), thick)
    drawn = cal.pixels if pixels_drawn is None else pixels_drawn
    hull = cv2.convexHull(np.asarray(drawn, np.float32).reshape(-1, 1, 2))
    cv2.polylines(img, [np.round(hull).astype(np.int32)], True, (0, 200, 255), max(1, thick // 2))
    for g, p, proj_src in zip(rep["gcps"], drawn, cal.pixels, strict=True):
        world_px = cal.to_image(cal.world[g["index"]][None])[0]
        d = world_px - proj_src
        metres = g["residualM"]
        norm = np.linalg.norm(d)
        tip = p + (d / norm * 100.0 * k * metres if norm > 0 else 0)
        c = tuple(int(round(x)) for x in p)
        cv2.circle(img, c, int(6 * k), (0, 0, 255), thick)
        if metres > 1e-3:
            cv2.arrowedLine(img, c, tuple(int(round(x)) for x in tip), (0, 255, 0), thick, tipLength=0.25)
        name = str(g["id"]) if g["id"] is not None else str(g["index"])
        lo = "" if g["looErrorM"] is None else f" loo {g['looErrorM']:.2f} m"
        text = f"{name}: {metres:.2f} m{lo}"
        (tw, th), _ = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, 0.5 * k, thick)
        # Keep the label inside the picture (below the title bar).
        tx = int(min(max(c[0] + 8 * k, 0), w - tw - 2))
        ty = int(min(max(c[1] - 8 * k, 30 * k + th + 2), h - 4))
        cv2.putText(img, text, (tx, ty), cv2.FONT_HERSHEY_SIMPLEX, 0.5 * k, (255, 255, 255), thick, cv2.LINE_AA)
    loo = "n/a" if rep["looRmseM"] is None else f"{rep['looRmseM']:.2f} m"
    title = (
        f"{rep['flight']}: {rep['numGcps']} GCPs, RMS {rep['rmseM']:.2f} m, leave-one-out {loo}, "
        f"ROI spanned {rep['roiSpan']:.0%}; arrows: 1 m = {int(100 * k)} px"
    )
    scale = 0.55 * k
    while scale > 0.3 and cv2.getTextSize(title, cv2.FONT_HERSHEY_SIMPLEX, scale, thick)[0][0] > w - 16 * k:
        scale *= 0.9
    cv2.rectangle(img, (0, 0), (w, int(30 * k)), (0, 0, 0), -1)
    cv2.putText(img, title, (int(8 * k), int(21 * k)), cv2.FONT_HERSHEY_SIMPLEX, scale, (255, 255, 255), thick, cv2.LINE_AA)  # fmt: skip
    path = Path(path)
    tmp = path.with_name(f".{path.name}.partial.png")
    if not cv2.imwrite(str(tmp), img):
        raise CalibrationError(f"{path}: cannot write the calibration picture")
    tmp.replace(path)


#: The report warns when the GCPs put the camera this much (share) off the recipe's altitude.
ALTITUDE_TOLERANCE = 0.2


def ransac_inliers(
    pixels: np.ndarray, world: np.ndarray, lens: Lens | None, threshold_m: float
) -> np.ndarray:
    """GCPs that agree with the RANSAC homography within ``threshold_m`` (boolean mask)."""
    px = np.asarray(pixels, float) if lens is None else lens.undistort(pixels)
    wd = np.asarray(world, float)
    centre = wd.mean(axis=0)
    if float(np.hypot(*centre)) > RECENTRE_BEYOND_M:  # UTM-size numbers: fit about the centroid, as fit_homography does
        wd = wd - centre
    _, mask = cv2.findHomography(px, wd, cv2.RANSAC, threshold_m, maxIters=5000, confidence=0.999)
    if mask is None:
        return np.ones(len(px), bool)
    return mask.ravel().astype(bool)


def _camera_check(
    flight: Flight, cal: Calibration, size: tuple[int, int], warnings: list[str], where: str
) -> dict[str, Any]:
    """The recovered camera, and a warning when the GCPs contradict the altitude."""
    from dtdata.geometry.ground import camera_from_calibration, camera_height_from_gcps

    cam = camera_from_calibration(cal, size, flight.view, flight.altitude, flight.pitch)
    implied = camera_height_from_gcps(cal, size) if flight.view == "oblique" else None
    if implied is not None and flight.altitude and flight.lens is None and flight.pitch is None:
        if abs(implied - flight.altitude) > ALTITUDE_TOLERANCE * flight.altitude:
            warnings.append(
                f"{where}: the GCPs put the camera {implied:.1f} m above the road but altitude is "
                f"{flight.altitude:g} m; check the altitude (height above the road, not above "
                "take-off) or the GCPs"
            )
    return {
        "heightM": round(cam.height_m, 3),
        "pitchDeg": round(cam.pitch_deg, 3),
        "focalPx": round(float(cam.K[0, 0]), 2),
        "heightFromGcpsM": None if implied is None else round(implied, 3),
    }


def calibrate_flight(
    flight: Flight, size: tuple[int, int], log_warnings: bool = True
) -> tuple[Calibration, dict[str, Any]]:
    """Fit a flight's ground calibration and make its report.

    Args:
        flight: The flight, with its GCPs in local metres (see :mod:`dtdata.recipe`).
        size: Reference frame ``(width, height)`` in pixels.
        log_warnings: Log the report's warnings (off for a check whose fit is made again later).

    Returns:
        The calibration and the report (:func:`calibration_report`).

    Raises:
        RecipeError: A GCP's pixel outside the frame.
        CalibrationError: A set that defines no homography, or a fit whose
            residual RMS exceeds ``calibration.max_rmse_m`` (the message
            holds the whole report, and says when the world frame is also
            a mirror image); it names the flight and the GCP.
    """
    where = f"{flight.field_path} ({flight.id})"
    pixels = np.array([g.pixel for g in flight.gcps], float).reshape(-1, 2)
    world = np.array([g.world for g in flight.gcps], float).reshape(-1, 2)
    ids = [g.id for g in flight.gcps]
    check_gcps_in_frame(pixels, size, where, ids)
    rejected: list[dict[str, Any]] = []
    try:
        if flight.gcp_fit == "ransac" and len(pixels) >= 6:
            keep = ransac_inliers(pixels, world, flight.lens, flight.gcp_ransac_m)
            if keep.sum() < 4:
                raise CalibrationError(
                    f"gcps: only {int(keep.sum())} GCPs agree within {flight.gcp_ransac_m:g} m; "
                    "expected at least 4 (check the GCPs or raise calibration.ransac_threshold_m)"
                )
            cal = fit_homography(pixels[keep], world[keep], flight.lens)
            off = cal.to_ground(pixels) - world
            for i in np.flatnonzero(~keep):
                rejected.append(
                    {"index": int(i), "id": ids[i], "pixel": pixels[i].tolist(), "world": world[i].tolist(),
                     "residualM": round(float(np.linalg.norm(off[i])), 4)}  # fmt: skip
                )
            pixels, world = pixels[keep], world[keep]
            ids = [g for g, k in zip(ids, keep, strict=True) if k]
        else:
            cal = fit_homography(pixels, world, flight.lens)
    except CalibrationError as exc:
        raise CalibrationError(f"{where}.{exc}") from None
    geo = None
    if flight.geo is not None:
        geo = {"latOrigin": flight.geo.lat0, "lonOrigin": flight.geo.lon0, "proj": flight.geo.proj}
    distances = [
        {"between": [a, b], "m": m, "residualM": round(r, 4)} for a, b, m, r in flight.gcp_distances
    ] or None
    rep = calibration_report(flight.id, flight.field_path, cal, flight.roi, size, ids, geo, distances)
    rep["rejected"] = rejected
    georef = getattr(flight, "georeference", None)
    rep["georeference"] = None if georef is None else georef.report
    if georef is not None and georef.report and not georef.report.get("used"):
        rep["warnings"].append(f"{where}: gives both gcps and georeference; the gcps are used, the orthophoto is not")
    for r in rejected:
        name = f"gcps[{r['index']}]" + ("" if r["id"] is None else f" (id {r['id']})")
        rep["warnings"].append(
            f"{where}: RANSAC left out {name}: {r['residualM']:.2f} m off the fit of the others"
        )
    default = default_max_rmse(cal)
    limit = default if flight.gcp_max_rmse_m is None else flight.gcp_max_rmse_m
    rep["maxRmseM"] = round(limit, 4)
    if cal.rmse_m > limit:
        raise CalibrationError(_failed_fit_message(where, cal, rep, limit, flight.gcp_max_rmse_m is None))
    rep["camera"] = _camera_check(flight, cal, size, rep["warnings"], where)
    for w in rep["warnings"] if log_warnings else ():
        log.warning("%s", w)
    return cal, rep


def default_max_rmse(cal: Calibration) -> float:
    """The default ``calibration.max_rmse_m`` of a fit: :data:`MAX_RMSE_PX` pixels of ground, at least :data:`MIN_MAX_RMSE_M`.

    The ground size of a pixel is the median over the GCPs (an oblique view's
    far GCPs see more ground per pixel than its near ones).

    Example:
        >>> from dtdata.geometry.calibrate import fit_homography
        >>> px = [(0, 0), (1000, 0), (1000, 500), (0, 500), (400, 300)]
        >>> round(default_max_rmse(fit_homography(px, [(u / 10, -v / 10) for u, v in px])), 6)
        1.0
    """
    mpp = [cal.metres_per_pixel(p) for p in cal.pixels]
    finite = [m for m in mpp if np.isfinite(m)]
    return max(MIN_MAX_RMSE_M, MAX_RMSE_PX * float(np.median(finite))) if finite else MIN_MAX_RMSE_M


def _failed_fit_message(where: str, cal: Calibration, rep: dict[str, Any], limit: float, is_default: bool) -> str:
    """The error of a fit beyond ``calibration.max_rmse_m``: one line of what and why, then the report."""
    how = (
        f"the default: {MAX_RMSE_PX:g} px of ground at {limit / MAX_RMSE_PX * 100:.1f} cm/px, at least {MIN_MAX_RMSE_M:g} m"
        if is_default and limit > MIN_MAX_RMSE_M
        else f"the default, at least {MIN_MAX_RMSE_M:g} m" if is_default else "as the recipe sets it"
    )
    head = (
        f"{where}.gcps: calibration failed: the GCPs' residual RMS is {cal.rmse_m:.2f} m, over "
        f"calibration.max_rmse_m {limit:.2f} m ({how})"
    )
    if mirrored(cal.pixels, cal.world):
        head += (
            "; the world coordinates are also a mirror image of the pixels (a left-handed ground frame): "
            "both were found. Fix the mirror first (swap x and y, or flip the sign of y), then the GCPs the "
            "report names"
        )
    else:
        head += (
            "; check the GCPs the report names (a wrong pixel or position, or points bent by lens "
            "distortion: give camera), leave blunders out with calibration.fit: ransac, or raise "
            "calibration.max_rmse_m"
        )
    return head + "\n" + report_text(rep)
