"""Stage runner: the tables of a recording from its tracks: geo columns, uncertainty, lanes, neighbours, recordingMeta."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pandas as pd

from dtdata import __version__
from dtdata.building.output import write_json_atomic
from dtdata.dataset.interactions import (
    HYSTERESIS_MARGIN_M,
    HYSTERESIS_SECONDS,
    annotate,
    overlapping_tracks,
)
from dtdata.dataset.lanes import LaneMap, PictureSampler, lane_map_for
from dtdata.dataset.tables import TrackInput
from dtdata.geometry.calibrate import (
    Calibration,
)
from dtdata.geometry.report import write_report_png
from dtdata.geometry.uncertainty import calibration_std, homography_covariance, registration_std_px
from dtdata.recipe import Flight, Recipe
from dtdata.types import FrameTransform
from dtdata.video.decode import (
    VideoInfo,
)

log = logging.getLogger(__name__)


_CLASS_COUNTS = {
    "car": "numCars",
    "van": "numVans",
    "truck": "numTrucks",
    "bus": "numBuses",
    "motorcycle": "numMotorcycles",
}


def add_geo(tracks: pd.DataFrame, flight: Flight) -> pd.DataFrame:
    """Latitude and longitude of every row when the GCPs were given as latitude/longitude."""
    if flight.geo is None or not len(tracks):
        return tracks
    lat, lon = flight.geo.to_geo(tracks[["xCenter", "yCenter"]].to_numpy())
    return tracks.assign(latitude=lat, longitude=lon)


def add_position_std(tracks: pd.DataFrame, cal: Calibration, transforms: list[FrameTransform]) -> pd.DataFrame:
    """positionStd of every row: calibration and registration uncertainty (see dtdata.geometry.uncertainty)."""
    if not len(tracks):
        return tracks
    px = tracks[["uRef", "vRef"]].to_numpy()
    cal_std = calibration_std(cal, homography_covariance(cal), px)
    frames = tracks["frame"].to_numpy()
    err = np.array([t.error_px for t in transforms])[frames]
    inl = np.array([t.inliers for t in transforms])[frames]
    g0, gx, gy = (cal.to_ground(px + d) for d in ((0, 0), (1, 0), (0, 1)))
    m_per_px = (np.linalg.norm(gx - g0, axis=1) + np.linalg.norm(gy - g0, axis=1)) / 2
    reg_std = registration_std_px(err, inl) * m_per_px
    return tracks.assign(positionStd=np.sqrt(cal_std**2 + reg_std**2))


def picture_sampler(image: np.ndarray, cal: Calibration) -> PictureSampler:
    """Grey levels of the reference picture at ground points (bilinear; NaN outside the picture)."""
    from scipy.ndimage import map_coordinates

    grey = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY).astype(np.float32) if image.ndim == 3 else image.astype(np.float32)
    h, w = grey.shape

    def sample(points_m: np.ndarray) -> np.ndarray:
        px = cal.to_image(points_m)
        out = np.full(len(px), np.nan)
        inside = np.isfinite(px).all(axis=1) & (px[:, 0] >= 0) & (px[:, 0] <= w - 1) & (px[:, 1] >= 0) & (px[:, 1] <= h - 1)
        out[inside] = map_coordinates(grey, [px[inside, 1], px[inside, 0]], order=1)
        return out

    return sample


def lanes_and_neighbours(
    flight: Flight,
    cal: Calibration,
    inputs: list[TrackInput],
    tracks: pd.DataFrame,
    meta: pd.DataFrame,
    fps: float,
    picture: PictureSampler | None = None,
) -> tuple[pd.DataFrame, pd.DataFrame, LaneMap]:
    """Lanes, neighbours, headways and overlaps; their per-track summaries in tracksMeta.

    Stationary vehicles (tracksMeta.stationary) do not shape the lanes, and
    one outside every lane gets no lane and no neighbours (see
    :func:`dtdata.dataset.interactions.annotate`).
    """
    standing = {int(t) for t in meta.loc[meta["stationary"].eq(True), "trackId"]}
    driving = ~tracks["trackId"].isin(standing).to_numpy()
    xy = tracks[["xCenter", "yCenter"]].to_numpy(np.float64)[driving]
    vxy = tracks[["xVelocity", "yVelocity"]].to_numpy(np.float64)[driving]
    track = tracks["trackId"].to_numpy()[driving]
    lane_map = lane_map_for(flight.lanes, cal.to_ground, xy, vxy, f"{flight.field_path}.lanes", picture, track)
    for w in lane_map.warnings:
        log.warning("%s: %s", flight.id, w)
    lengths = {t.track_id: t.length for t in inputs}
    widths = {t.track_id: t.width for t in inputs}
    spec = flight.lanes
    margin = spec.hysteresis_m if spec else HYSTERESIS_MARGIN_M
    seconds = spec.hysteresis_s if spec else HYSTERESIS_SECONDS
    tracks, changes = annotate(tracks, lane_map, lengths, fps, margin, seconds, standing)
    overlap = overlapping_tracks(tracks, lengths, widths, standing)
    meta = meta.copy()
    if lane_map.lanes:
        meta["numLaneChanges"] = pd.array([changes.get(int(t)) for t in meta["trackId"]], dtype="Int32")
    g = tracks.groupby("trackId")
    for col, src in (("minDHW", "dhw"), ("minTHW", "thw"), ("minTTC", "ttc")):
        meta[col] = meta["trackId"].map(g[src].min())
    meta["flagOverlap"] = meta["trackId"].isin(overlap)
    return tracks, meta, lane_map


def lanes_manifest(lane_map: LaneMap) -> dict[str, Any]:
    return {
        "source": lane_map.source,
        "warnings": list(lane_map.warnings),
        "lanes": [
            {"id": ln.id, "width": ln.width, "centerline": np.round(ln.centerline, 3).tolist()}
            | ({} if np.isinf(ln.reach) else {"reach": ln.reach})
            for ln in lane_map.lanes
        ],
    }


def recording_meta(
    recipe: Recipe,
    flight: Flight,
    info: VideoInfo,
    cal: Calibration,
    meta: pd.DataFrame,
    tracks: pd.DataFrame,
    transforms: list[FrameTransform],
    first: int,
) -> pd.DataFrame:
    num_frames = len(transforms)
    counts = meta["class"].value_counts().to_dict() if len(meta) else {}
    loc = flight.location
    row: dict[str, Any] = {
        "recordingId": flight.id,
        "datasetName": recipe.name,
        "locationId": loc.id,
        "frameRate": info.fps,
        "speedLimit": None if loc.speed_limit_kmh is None else loc.speed_limit_kmh / 3.6,
        "date": loc.date,
        "startTime": loc.start_time,
        "duration": num_frames / info.fps,
        "numFrames": num_frames,
        "numTracks": len(meta),
    }
    for cls, col in _CLASS_COUNTS.items():
        row[col] = int(counts.get(cls, 0))
    row["numStationaryVehicles"] = int(meta["stationary"].eq(True).sum())
    row.update(
        {
            "totalDrivenDistance": float(meta["traveledDistance"].sum()) if len(meta) else 0.0,
            "totalDrivenTime": float(meta["numFrames"].sum() / info.fps) if len(meta) else 0.0,
            "altitude": flight.altitude,
            "view": flight.view,
            "frameWidth": info.width,
            "frameHeight": info.height,
            "numGcps": len(cal.pixels),
            "gcpRmse": cal.rmse_m,
            "latOrigin": None if flight.geo is None else flight.geo.lat0,
            "lonOrigin": None if flight.geo is None else flight.geo.lon0,
            "numLanes": None,
            "medianPositionStd": median_or_none(tracks["positionStd"].tolist()) if len(tracks) else None,
            "numDegradedFrames": int(sum(not t.ok for t in transforms)),
            "videoStart": first / info.fps,
            "dtdataVersion": __version__,
        }
    )
    return pd.DataFrame([row])


def median_or_none(values: list[float]) -> float | None:
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    return float(np.median(v)) if len(v) else None


def write_calibration(
    cal: Calibration, report: dict[str, Any], folder: Path, ref_image: np.ndarray | None, roi: Any
) -> None:
    """calibration.json and, with a reference picture, calibration.png (GCPs, residual arrows)."""
    write_json_atomic(folder / "calibration.json", report)
    if ref_image is not None:
        write_report_png(folder / "calibration.png", ref_image, report, cal, roi)
