"""Stage runner: the detector a flight's recipe asks for, and its detections in reference pixels."""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from dtdata import registry
from dtdata.building.executor import file_sha256
from dtdata.detect import Detector
from dtdata.detect.motion import MotionConfig, MotionDetector
from dtdata.detect.motion.split import Silhouettes
from dtdata.errors import RecipeError
from dtdata.geometry.calibrate import Calibration
from dtdata.geometry.ground import (
    camera_from_calibration,
    reference_projection,
)
from dtdata.ground_map import metres_per_px
from dtdata.recipe import Flight
from dtdata.stages.common import PREFETCH
from dtdata.types import Detections, FrameTransform
from dtdata.video.decode import (
    VideoInfo,
    View,
    iter_frame_views,
    iter_frames,
    prefetch,
)
from dtdata.video.warp import (
    box_to_frame,
    scale_matrix,
    valid_mask,
    valid_mask_scaled,
    warp,
    warp_scaled,
)

log = logging.getLogger(__name__)


# Auto processing scale of the built-in detector: a car (4.5 m) keeps at least
# this many pixels of length at the coarsest place of the picture (0.06 m per
# pixel, as in the 1280x720 flights at 50 m; at 62 px, dense traffic at 30 m
# loses tracks, see docs/benchmarks.md), and the scale is a multiple of
# 1/_SCALE_STEPS (a scale over 1 - 1/_SCALE_STEPS is 1).
AUTO_CAR_PX = 75.0


_CAR_LENGTH_M = 4.5


_SCALE_STEPS = 8


def detection_scale(flight: Flight, info: VideoInfo, cal: Calibration | None) -> float:
    """The processing scale of the flight's built-in detector (``detector.scale``).

    ``auto`` is the largest reduction at which a 4.5 m car still spans
    ``AUTO_CAR_PX`` pixels at the coarsest place of the picture (inside the
    region of interest when there is one), from the calibration's metres
    per pixel, in steps of 1/8; 1 without a calibration, for other
    detectors and for the ``deepsort`` tracker (its appearance features
    need the full picture).

    Raises:
        RecipeError: A scale below 1 is asked for with the ``deepsort`` tracker.
    """
    d = flight.settings.detector
    if d.name != "motion":
        return 1.0
    deepsort = flight.settings.tracker.name == "deepsort"
    if d.scale != "auto":
        scale = float(d.scale)
        if scale < 1.0 and deepsort:
            raise RecipeError(
                f"{flight.field_path}.detector.scale: {scale:g} needs a tracker without appearance "
                "features; deepsort crops full-resolution frames (use scale: 1 or auto)"
            )
        return scale
    if cal is None or deepsort:
        return 1.0
    mpp = coarsest_metres_per_px(flight, info, cal)
    if not np.isfinite(mpp) or mpp <= 0:
        return 1.0
    raw = AUTO_CAR_PX * mpp / _CAR_LENGTH_M
    scale = float(np.ceil(raw * _SCALE_STEPS) / _SCALE_STEPS)
    return 1.0 if scale > 1.0 - 1.0 / _SCALE_STEPS else scale


def coarsest_metres_per_px(flight: Flight, info: VideoInfo, cal: Calibration) -> float:
    """Largest ground size of one reference pixel (m, square root of its area) over a grid of the picture."""
    mpp = _grid_metres_per_px(flight, info, cal)
    return float(mpp.max()) if np.all(np.isfinite(mpp)) else float("inf")


def median_metres_per_px(flight: Flight, info: VideoInfo, cal: Calibration) -> float | None:
    """Median ground size of one reference pixel (m) over the region of interest; None where unknown."""
    mpp = _grid_metres_per_px(flight, info, cal)
    mpp = mpp[np.isfinite(mpp) & (mpp > 0)]
    return float(np.median(mpp)) if len(mpp) else None


def _grid_metres_per_px(flight: Flight, info: VideoInfo, cal: Calibration) -> np.ndarray:
    xs = np.linspace(0.5, info.width - 1.5, 13)
    ys = np.linspace(0.5, info.height - 1.5, 13)
    p = np.stack(np.meshgrid(xs, ys), -1).reshape(-1, 2)
    if flight.roi is not None:
        roi = np.array(flight.roi, np.float32).reshape(-1, 1, 2)
        inside = np.array([cv2.pointPolygonTest(roi, (float(x), float(y)), False) >= 0 for x, y in p])
        p = p[inside] if inside.any() else p
    return metres_per_px(cal.to_ground, p)


def make_detector(
    flight: Flight,
    info: VideoInfo,
    background: np.ndarray | None,
    roi_mask: np.ndarray | None,
    cal: Calibration | None,
) -> Detector:
    """The flight's detector: the built-in one (with its metric scale from the
    calibration), an ONNX model, or imported detections."""
    d = flight.settings.detector
    if d.name == "onnx":
        try:
            return registry.resolve("detector", "onnx")(
                d.model,
                class_map=d.class_map,
                class_names=d.class_names,
                score_threshold=0.25 if d.score_threshold is None else d.score_threshold,
                iou_threshold=d.nms_iou,
                tile_size=d.tile_size,
                tile_overlap=d.tile_overlap,
            )
        except RecipeError as exc:
            raise RecipeError(f"{flight.field_path}.detector.{exc}") from None
    if d.name == "learned":
        return registry.resolve("detector", "learned")(
            d.model, score_threshold=d.score_threshold, gsd=None if cal is None else median_metres_per_px(flight, info, cal)
        )
    if d.name == "file":
        return registry.resolve("detector", "file")(d.path, d.format, (info.width, info.height), d.space)
    if background is None:
        raise ValueError(f"{flight.field_path}: the motion detector needs the flight's background")
    small = (background.shape[1], background.shape[0])
    if small != (info.width, info.height):
        return ScaledDetector(flight, info, background, roi_mask, cal)
    return motion_detector(flight, info, background, roi_mask, cal)


def motion_detector(
    flight: Flight,
    info: VideoInfo,
    background: np.ndarray,
    roi_mask: np.ndarray | None,
    cal: Calibration | None,
    S: np.ndarray | None = None,
) -> MotionDetector:
    """The built-in detector of a flight on reference pixels, or on reference
    pixels reduced by the scale matrix ``S`` (see :func:`scale_matrix`).

    At a reduced scale the pixel settings (``min_area_px``, ``morph_kernel_px``
    to the nearest odd size, the region of interest) are scaled to match, and
    the ground mapping and the oblique silhouettes take reduced pixels.
    """
    d = flight.settings.detector
    sx, sy = (1.0, 1.0) if S is None else (float(S[0, 0]), float(S[1, 1]))
    min_area, kernel, roi = d.min_area_px, d.morph_kernel_px, roi_mask
    if S is not None:
        min_area = d.min_area_px * sx * sy
        kernel = _odd_kernel(d.morph_kernel_px * (sx + sy) / 2)
        size = (background.shape[1], background.shape[0])
        roi = None if roi_mask is None else cv2.resize(roi_mask, size, interpolation=cv2.INTER_NEAREST)
    to_ground = None
    silhouettes = None
    if cal is not None:
        to_ground = cal.to_ground
        if S is not None:
            S_inv = np.linalg.inv(S)

            def to_ground(p: np.ndarray) -> np.ndarray:
                q = np.asarray(p, np.float64).reshape(-1, 2)
                return cal.to_ground(q * (S_inv[0, 0], S_inv[1, 1]) + (S_inv[0, 2], S_inv[1, 2]))

        if flight.view != "top-down":
            # Oblique: blobs are sized and split by the silhouettes of vehicles seen by the camera.
            camera = camera_from_calibration(cal, (info.width, info.height), flight.view, flight.altitude, flight.pitch)
            project = reference_projection(camera, cal.lens)
            if S is not None:
                full_project = project

                def project(points: np.ndarray) -> np.ndarray:
                    return full_project(points) * (sx, sy) + (S[0, 2], S[1, 2])

            silhouettes = Silhouettes(project, to_ground, d.max_vehicle_width_m)
    config = MotionConfig(
        threshold=d.threshold,
        low_threshold=d.low_threshold,
        min_area_px=min_area,
        max_area_fraction=d.max_area_fraction,
        morph_kernel_px=kernel,
        min_area_m2=d.min_area_m2,
        max_vehicle_width_m=d.max_vehicle_width_m,
        max_car_length_m=d.max_car_length_m,
        update_seconds=d.update_seconds,
        fps=info.fps,
        shadow_ratio=(d.shadow_low, d.shadow_high) if d.shadow_suppression else None,
        hold_frames=int(round(d.hold_seconds * info.fps)),
        colour_cut=flight.view == "top-down",
        scale=(sx + sy) / 2,
    )
    built_in = registry.resolve("detector", "motion")
    return built_in(background, config, roi, to_ground=to_ground, silhouettes=silhouettes)


def _odd_kernel(size_px: float) -> int:
    """The odd kernel size nearest to ``size_px`` (at least 1): an even one would shift the blobs by half a pixel."""
    return max(1, 2 * int(round((size_px - 1.0) / 2.0)) + 1)


class ScaledDetector:
    """The built-in detector at a processing scale below 1.

    It works on frames warped into the reference frame reduced to the size
    of ``background``; its pixel settings (``min_area_px``,
    ``morph_kernel_px`` to the nearest odd size, the region of interest) are scaled to match, its
    ground mapping takes reduced pixels, and its boxes are returned in
    full-resolution reference pixels.
    """

    def __init__(
        self,
        flight: Flight,
        info: VideoInfo,
        background: np.ndarray,
        roi_mask: np.ndarray | None,
        cal: Calibration | None,
    ) -> None:
        self.size = (background.shape[1], background.shape[0])
        self.S = scale_matrix(self.size, (info.width, info.height))
        self._sx, self._sy = float(self.S[0, 0]), float(self.S[1, 1])
        self.detector = motion_detector(flight, info, background, roi_mask, cal, self.S)

    def detect(self, frame_ref: np.ndarray, index: int, valid: np.ndarray | None = None) -> Detections:
        """Detections of one reduced reference-aligned frame, in full-resolution reference pixels."""
        dets = self.detector.detect(frame_ref, index, valid)
        if len(dets) == 0:
            return dets
        sx, sy = self._sx, self._sy
        # Pixel centres sit at integers in both pictures: x_full = (x_small + 0.5) / s - 0.5.
        boxes = (dets.boxes + 0.5) / (sx, sy, sx, sy) - 0.5
        oriented = None
        if dets.oriented is not None:
            o = dets.oriented.copy()
            o[:, 0] = (o[:, 0] + 0.5) / sx - 0.5
            o[:, 1] = (o[:, 1] + 0.5) / sy - 0.5
            o[:, 2:4] /= (sx + sy) / 2
            oriented = o
        return dataclasses.replace(dets, boxes=boxes, oriented=oriented)


def iter_detections(
    flight: Flight,
    video: Path,
    info: VideoInfo,
    transforms: list[FrameTransform],
    background: np.ndarray | None,
    roi_mask: np.ndarray | None,
    first: int,
    cal: Calibration | None = None,
) -> Iterator[tuple[int, Detections]]:
    """Detections of every frame in reference pixels, as ``(frame index, Detections)``.

    Frames are decoded one at a time, warped into the reference frame with
    their transform and given to the flight's detector.
    """
    detector = make_detector(flight, info, background, roi_mask, cal)
    if flight.settings.detector.name == "file":
        # Imported boxes: no decoding; frame boxes are mapped into the reference frame.
        for k, t in enumerate(transforms):
            dets = detector.detect(None, first + k)
            yield first + k, dets_to_reference(dets, t)
        return
    for i, dets, _ in detect_frames(detector, video, info, transforms, first):
        yield i, dets


def detect_frames(
    detector: Any, video: Path, info: VideoInfo, transforms: list[FrameTransform], first: int
) -> Iterator[tuple[int, Detections, np.ndarray]]:
    """Decode each frame, warp it into the reference frame, detect: ``(index, detections, warped frame)``.

    A detector at a processing scale below 1 (:class:`ScaledDetector`) gets
    frames scaled while decoding and warped into the reduced reference frame.
    """
    size = (info.width, info.height)
    stop = first + len(transforms)
    if isinstance(detector, ScaledDetector):
        small, S = detector.size, detector.S
        for i, (img,) in prefetch(iter_frame_views(video, [View(*small, "bgr24")], first, stop), PREFETCH):
            t = transforms[i - first]
            ref = warp_scaled(img, t, S, small)
            yield i, detector.detect(ref, i, valid_mask_scaled(t, S, small)), ref
        return
    for i, img in prefetch(iter_frames(video, first, stop), PREFETCH):
        t = transforms[i - first]
        ref = warp(img, t, size)
        yield i, detector.detect(ref, i, valid_mask(t, size)), ref


def detection_cache(
    flight: Flight, video: Path, first: int, stop: int, cache_dir: Path | None
) -> tuple[Any, str, dict[str, Any]]:
    """The recording's detection cache, the key of these frames and settings, and the settings.

    The cache is None where detections are not cached (no cache folder,
    ``detector.cache: false``, imported detections).
    """
    if cache_dir is None or not flight.settings.detector.cache or flight.settings.detector.name == "file":
        return None, "", {}
    from dtdata.detect.cache import DetectionCache, cache_key

    settings: dict[str, Any] = {
        "detector": dataclasses.asdict(flight.settings.detector),
        "stabilization": dataclasses.asdict(flight.settings.stabilization),
        "frames": [first, stop],
        "reference_frame": flight.reference_frame,
        "roi": flight.roi,
        "gcps": [(g.pixel, g.world) for g in flight.gcps],
    }
    d = flight.settings.detector
    model = model_file(d)
    if model is not None:
        settings["model_sha256"] = file_sha256(model, cache_dir) if model.is_file() else None
    return DetectionCache(cache_dir, flight.id), cache_key(file_sha256(video, cache_dir), settings), settings


def model_file(d: Any) -> Path | None:
    """The model file a detector reads (the shipped one for ``learned`` without ``model``)."""
    if d.name == "onnx" and d.model:
        return Path(d.model)
    if d.name == "learned":
        from dtdata.detect.learned import default_model_path

        return Path(d.model) if d.model else default_model_path()
    return None


def cached_detections(
    flight: Flight,
    video: Path,
    info: VideoInfo,
    transforms: list[FrameTransform],
    background: np.ndarray | None,
    roi_mask: np.ndarray | None,
    first: int,
    cal: Calibration | None,
    cache_dir: Path | None,
) -> Iterator[tuple[int, Detections]]:
    """:func:`iter_detections` through the HDF5 detection cache of the recording."""
    cache, key, settings = detection_cache(flight, video, first, first + len(transforms), cache_dir)
    if cache is None:
        yield from iter_detections(flight, video, info, transforms, background, roi_mask, first, cal)
        return
    hit = cache.load(key)
    if hit is not None and len(hit) == len(transforms):
        log.info("%s: detections read from %s", flight.id, cache.path)
        for dets in hit:
            yield dets.frame, dets
        return
    done: list[Detections] = []
    for i, dets in iter_detections(flight, video, info, transforms, background, roi_mask, first, cal):
        done.append(dets)
        yield i, dets
    cache.store(key, done, settings)


def dets_to_reference(dets: Detections, t: FrameTransform) -> Detections:
    if dets.space == "reference" or len(dets) == 0:
        return dataclasses.replace(dets, space="reference")
    boxes = np.array([box_to_frame(b, np.linalg.inv(t.H)) for b in dets.boxes])
    return dataclasses.replace(dets, boxes=boxes, space="reference", oriented=None)
