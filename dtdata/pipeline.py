"""The build: wires the stages for every flight of a recipe.

This is the only module that imports the stages. Per flight it resolves
the video (rendering a synthetic flight first if the recipe asks for one),
registers every frame to the reference frame, builds the background model,
detects and tracks vehicles in reference pixels, maps them to the ground
with the GCP homography, smooths them into kinematics, and writes the
tables and a manifest into a staging folder that is swapped into place when
the recording is complete.

Example:
    >>> from dtdata.pipeline import build
    >>> result = build("recipes/demo.yaml")  # doctest: +SKIP
    >>> result.recordings[0].folder  # doctest: +SKIP
    PosixPath('build/demo/demo01')
"""

from __future__ import annotations

import dataclasses
import errno
import functools
import hashlib
import json
import logging
import platform
import shutil
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pandas as pd
import pyarrow.parquet as pq

from dtdata import __version__, registry, schema, stage_cache
from dtdata.calib_report import calibrate_flight, write_report_png
from dtdata.calibrate import (
    CLASS_HEIGHT_M,
    Calibration,
    box_anchor,
    metres_per_px,
    top_down_footprint,
)
from dtdata.detect.motion import MotionDetector, median_background, modal_background
from dtdata.detect.split import Silhouettes, reference_projection
from dtdata.errors import InputError, OutputError, RecipeError, SchemaError
from dtdata.executor import default_jobs, file_sha256, flight_key, recorded_key, run_tasks
from dtdata.ground import (
    FIT_DROPS,
    VEHICLE_DIMS_M,
    CameraGeometry,
    FootprintFits,
    camera_from_calibration,
    fit_class,
    footprint_candidates,
    footprint_centres,
    refit_without_edge,
)
from dtdata.interactions import (
    HYSTERESIS_MARGIN_M,
    HYSTERESIS_SECONDS,
    annotate,
    overlapping_tracks,
)
from dtdata.kinematics import smooth_track, travel_axis
from dtdata.lanes import LaneMap, PictureSampler, lane_map_for
from dtdata.output import BuildFolder, write_json_atomic
from dtdata.recipe import Flight, Recipe, load_recipe
from dtdata.resources import code_version
from dtdata.stabilize import Registrar, RegistrationLimits, identity_transform, transforms_table
from dtdata.tables import TrackInput, classify_size, tracks_meta_table, tracks_table
from dtdata.types import Detections, FrameTransform, TrackedBoxes
from dtdata.uncertainty import calibration_std, homography_covariance, registration_std_px
from dtdata.validation import validate_recording
from dtdata.video import (
    SKIP_LEVELS,
    VideoInfo,
    View,
    iter_frame_views,
    iter_frames,
    iter_sparse_frames,
    prefetch,
    probe,
    to_view,
)

__all__ = ["build", "BuildResult", "RecordingResult", "Progress", "resolve_flight", "reference_image"]

log = logging.getLogger(__name__)

#: ``progress(flight id, stage, done, total)``; total is 0 when unknown.
Progress = Callable[[str, str, int, int], None]

# Boxes within this many pixels of the frame edge count as cut by it.
# A measured position this far (m) from the smoothed path suggests an identity switch.
_ID_SWITCH_RESIDUAL_M = 2.0
# A box this close to the frame border (px, at least; or 1.2 % of the frame's
# longer side) is taken as cut: detectors lose a few pixels at the border
# (warping, masks), so a leaving vehicle's box stops short of the edge.
_BORDER_MARGIN_PX = 8
_BORDER_MARGIN_FRACTION = 0.012
# Consecutive whole boxes that mark a vehicle as fully in view (see _settled).
_SETTLED_RUN = 5
# The noise of a measured position grows by this multiple of how far the
# box's fitted size is from the vehicle's (the fit pulls sizes towards the
# class prior, so the box itself differs by more).
_SIZE_NOISE_SHARE = 2.0
# Imported boxes are cut when they reach the outermost pixel (boxes clipped to
# [0, w-1] x [0, h-1] or to [0, w] x [0, h]).
_EXACT_BORDER_PX = 0.01

# Auto processing scale of the built-in detector: a car (4.5 m) keeps at least
# this many pixels of length at the coarsest place of the picture (0.06 m per
# pixel, as in the 1280x720 flights at 50 m; at 62 px, dense traffic at 30 m
# loses tracks, see docs/benchmarks.md), and the scale is a multiple of
# 1/_SCALE_STEPS (a scale over 1 - 1/_SCALE_STEPS is 1).
_AUTO_CAR_PX = 75.0
_CAR_LENGTH_M = 4.5
_SCALE_STEPS = 8
# Frames decoded ahead of the stage that uses them (in a thread).
_PREFETCH = 3

_CLASS_COUNTS = {
    "car": "numCars",
    "van": "numVans",
    "truck": "numTrucks",
    "bus": "numBuses",
    "motorcycle": "numMotorcycles",
}


@dataclass(frozen=True)
class RecordingResult:
    """One finished recording."""

    recording_id: str
    folder: Path
    num_tracks: int
    num_frames: int
    timings: dict[str, float]
    skipped: bool = False
    reused: tuple[str, ...] = ()


@dataclass(frozen=True)
class BuildResult:
    """A finished build."""

    output: Path
    recordings: tuple[RecordingResult, ...]


def _noop(flight: str, stage: str, done: int, total: int) -> None:
    return None


def build(
    recipe: Recipe | str | Path,
    out: str | Path | None = None,
    progress: Progress | None = None,
    jobs: int | None = None,
    executor: str = "local",
    address: str | None = None,
    force: bool = False,
) -> BuildResult:
    """Build every flight of a recipe into per-recording Parquet tables.

    Flights whose recording is up to date (same flight key in its
    manifest) are skipped unless ``force``; the others run as independent
    tasks, each writing its recording folder atomically.

    Args:
        recipe: A loaded recipe or the path of a recipe file.
        out: Output folder; overrides the recipe's ``dataset.output``.
        progress: Optional callback ``(flight id, stage, done, total)``.
        jobs: Flights built at once (processes for ``local``); default one
            per core, at most one per flight; 1 builds in this process.
        executor: ``local`` (this machine) or ``ray`` (a Ray cluster; needs
            the ``ray`` extra and a build folder every node can write).
        address: Ray cluster address; default: start Ray locally.
        force: Rebuild flights even when they are up to date.

    Returns:
        Where the recordings were written, with counts and timings; skipped
        flights have ``skipped=True``.

    Raises:
        RecipeError, UsageError: The recipe or the output folder is unusable.
        InputError, CalibrationError, SchemaError: A flight's data failed
            (the first failure, after every other flight has finished).

    Example:
        >>> build("recipes/demo.yaml", out="/tmp/demo")  # doctest: +SKIP
    """
    if not isinstance(recipe, Recipe):
        recipe = load_recipe(recipe)
    progress = progress or _noop
    folder = BuildFolder(out if out is not None else recipe.output, dataset=recipe.name)
    for f in recipe.flights:
        folder.check_recording_slot(f.id)
    # Check every input before writing anything.
    for f in recipe.flights:
        if f.video is not None:
            probe(f.video)
        if f.truth is not None and not f.truth.is_file():
            raise InputError(f"{f.truth}: ground truth file of {f.field_path}.truth not found")
    folder.ensure()
    results: dict[str, RecordingResult] = {}
    tasks = []
    for f in recipe.flights:
        key = flight_key(recipe, f, folder.cache)
        target = folder.path / f.id
        if not force and recorded_key(target) == key:
            log.info("%s: up to date, skipped", f.id)
            results[f.id] = _skipped(f.id, target)
            continue
        tasks.append((f.id, (recipe, f.id, str(folder.path), key)))
    n_jobs = default_jobs(len(tasks)) if jobs is None else max(1, int(jobs))
    failures = []
    for fid, res, exc in run_tasks(_flight_task, tasks, n_jobs, executor, address, progress):
        if exc is not None:
            failures.append((fid, exc))
        else:
            results[fid] = res
    folder.write_dataset_view(schema.TABLES + schema.EXTRA_TABLES)
    if failures:
        fid, exc = failures[0]
        if len(failures) > 1:
            others = ", ".join(f for f, _ in failures[1:])
            log.error("also failed: %s", others)
        raise exc
    return BuildResult(folder.path, tuple(results[f.id] for f in recipe.flights))


def _flight_task(
    recipe: Recipe, flight_id: str, folder_path: str, key: str, progress: Progress | None = None
) -> RecordingResult:
    """One flight as a task for :func:`dtdata.executor.run_tasks`.

    A file system error while the flight is built (a full disk, a folder that
    cannot be written) becomes an :class:`OutputError` naming the flight and
    the file; the recording is staged, so its earlier version and every
    finished recording stay as they were.
    """
    folder = BuildFolder(folder_path, dataset=recipe.name)
    flight = recipe.flight(flight_id)
    try:
        return _build_flight(recipe, flight, folder, progress or _noop, key)
    except OSError as exc:
        raise OutputError(_os_error_message(flight, folder, exc)) from None


def _os_error_message(flight: Flight, folder: BuildFolder, exc: OSError) -> str:
    where = f" ({exc.filename})" if exc.filename else ""
    if exc.errno == errno.ENOSPC or "No space left on device" in str(exc):
        what = "the disk is full"
        todo = "free some space (or choose another --out) and run the build again: it builds only what is missing"
    else:
        what = exc.strerror or str(exc)
        todo = "fix the cause and run the build again: it builds only what is missing"
    return (
        f"{flight.field_path} ({flight.id}): {what}{where}; the recording was not written and "
        f"the recordings already finished in {folder.path} are intact. {todo.capitalize()}"
    )


def _skipped(flight_id: str, target: Path) -> RecordingResult:
    manifest = json.loads((target / "manifest.json").read_text())
    rec = pq.read_table(target / "recordingMeta.parquet").to_pandas()
    return RecordingResult(
        flight_id,
        target,
        int(rec.loc[0, "numTracks"]),
        int(rec.loc[0, "numFrames"]),
        dict(manifest.get("timings") or {}),
        skipped=True,
    )
def resolve_flight(
    recipe: Recipe | str | Path, flight_id: str, out: str | Path | None = None
) -> tuple[Flight, Path, VideoInfo]:
    """A flight of a recipe with its video (a synthetic flight is rendered into the build cache).

    Raises:
        UsageError: No flight has this id.
        InputError: The video is missing or unreadable.
    """
    from dtdata.errors import UsageError

    if not isinstance(recipe, Recipe):
        recipe = load_recipe(recipe)
    try:
        flight = recipe.flight(flight_id)
    except KeyError:
        known = ", ".join(f.id for f in recipe.flights)
        raise UsageError(f"{recipe.path or 'recipe'}: no flight {flight_id!r}; expected one of: {known}") from None
    folder = BuildFolder(out if out is not None else recipe.output, dataset=recipe.name)
    if flight.synthetic is not None:
        folder.ensure()
    flight, video, _ = _resolve_video(flight, folder, _noop)
    return flight, video, probe(video)


def reference_image(flight: Flight, video: Path, grey_size: tuple[int, int] | None = None) -> np.ndarray:
    """The flight's reference frame, BGR; or grey at ``grey_size`` (scaled while decoding).

    Raises:
        InputError: The frame cannot be decoded.
    """
    i = flight.reference_frame
    if grey_size is None:
        ref = next(iter_frames(video, i, i + 1), None)
    else:
        ref = next(((k, v[0]) for k, v in iter_frame_views(video, [View(*grey_size, "gray")], i, i + 1)), None)
    if ref is None:
        raise InputError(f"{video}: cannot decode reference frame {i} of {flight.field_path}")
    return ref[1]


# -- one flight -------------------------------------------------------------------


@dataclass
class _Timer:
    timings: dict[str, float] = field(default_factory=dict)

    def add(self, stage: str, t0: float) -> None:
        self.timings[stage] = round(self.timings.get(stage, 0.0) + time.perf_counter() - t0, 4)


def _build_flight(
    recipe: Recipe, flight: Flight, folder: BuildFolder, progress: Progress, key: str | None = None
) -> RecordingResult:
    timer = _Timer()
    t0 = time.perf_counter()
    imported = None
    if flight.tracks is not None:
        imported = _read_tracks(flight)
    if flight.video is None and flight.synthetic is None and imported is not None:
        video, truth = flight.tracks.path, flight.truth
        info = _tracks_info(flight, imported)
    else:
        flight, video, truth = _resolve_video(flight, folder, progress)
        info = probe(video)
    timer.add("synthesize+probe", t0)
    first, stop = _frame_range(flight, info)
    if flight.reference_frame >= (info.num_frames or stop):
        raise InputError(
            f"{flight.field_path}.reference_frame: frame {flight.reference_frame} is past the end "
            f"of {video} ({info.num_frames} frames)"
        )
    cal, cal_report = calibrate_flight(flight, (info.width, info.height))
    roi_mask = _roi_mask(flight, info)

    # Registration, detection and tracking are the slow stages: their result
    # is cached under the build folder, keyed by everything they depend on,
    # so a change of smoothing or lanes re-runs only the later stages.
    stage_key = _tracking_key(flight, video, folder)
    cached = stage_cache.load(folder.cache, flight.id, "tracking", stage_key)
    if cached is not None:
        transforms, tracked = cached
        reused = ("tracking",)
        log.info("%s: registration, detection and tracking reused from the cache", flight.id)
    else:
        reused = ()
        transforms, tracked = _track_flight(
            flight, video, info, first, stop, roi_mask, cal, progress, timer, imported, folder
        )
        stage_cache.store(folder.cache, flight.id, "tracking", stage_key, (transforms, tracked))

    t0 = time.perf_counter()
    camera = camera_from_calibration(cal, (info.width, info.height), flight.view, flight.altitude, flight.pitch)
    inputs = _kinematics(flight, tracked, cal, info, first, transforms, camera, exact_boxes=imported is not None)
    timer.add("kinematics", t0)

    t0 = time.perf_counter()
    num_frames = len(transforms)
    tracks = _add_geo(tracks_table(inputs, info.fps), flight)
    tracks = _add_position_std(tracks, cal, transforms)
    meta = tracks_meta_table(inputs, info.fps)
    if len(meta):
        meta["meanPositionStd"] = meta["trackId"].map(tracks.groupby("trackId")["positionStd"].mean())
    timer.add("tables", t0)
    t0 = time.perf_counter()
    # Imported tracks without a video have no picture to draw on or read lane lines from.
    ref_image = None if flight.video is None and flight.synthetic is None else reference_image(flight, video)
    picture = None if ref_image is None else _picture_sampler(ref_image, cal)
    tracks, meta, lane_map = _interactions(flight, cal, inputs, tracks, meta, info.fps, picture)
    timer.add("lanes+neighbours", t0)
    t0 = time.perf_counter()
    rec = _recording_meta(recipe, flight, info, cal, meta, tracks, transforms, first)
    rec["numLanes"] = len(lane_map.lanes) if lane_map.lanes else None
    with folder.stage(flight.id) as staging:
        for name, df in (("tracks", tracks), ("tracksMeta", meta), ("recordingMeta", rec)):
            pq.write_table(schema.to_arrow(name, df), staging / f"{name}.parquet")
        frames = pd.DataFrame(transforms_table(transforms, info.fps, first))
        pq.write_table(schema.to_arrow("frames", frames), staging / "frames.parquet")
        _write_calibration(cal, cal_report, staging, ref_image, flight.roi)
        report = validate_recording(staging)
        if not report.ok:
            raise SchemaError(f"{flight.field_path}: built tables break their schema:\n{report.to_text(limit=10)}")
        timer.add("write", t0)
        manifest = _manifest(recipe, flight, video, truth, info, cal, transforms, timer.timings, folder.cache)
        manifest["lanes"] = _lanes_manifest(lane_map)
        manifest["flightKey"] = key
        manifest["stageKeys"] = {"tracking": stage_key}
        manifest["reusedStages"] = list(reused)
        manifest["calibration"].update(
            {k: cal_report[k] for k in ("looRmseM", "looMaxM", "roiSpan", "conditionNumber", "warnings")}
        )
        write_json_atomic(staging / "manifest.json", manifest)
    log.info("%s: %d tracks over %d frames", flight.id, len(meta), num_frames)
    return RecordingResult(flight.id, folder.path / flight.id, len(meta), num_frames, timer.timings, reused=reused)


def _track_flight(
    flight: Flight,
    video: Path,
    info: VideoInfo,
    first: int,
    stop: int,
    roi_mask: np.ndarray | None,
    cal: Calibration,
    progress: Progress,
    timer: _Timer,
    imported: Any,
    folder: BuildFolder,
) -> tuple[list[FrameTransform], TrackedBoxes]:
    """Registration, background, detection and tracking of one flight (or its imported tracks)."""
    t0 = time.perf_counter()
    has_video = flight.video is not None or flight.synthetic is not None
    scale = detection_scale(flight, info, cal) if has_video and imported is None else 1.0
    if scale < 1.0:
        return _reduced_track_flight(flight, video, info, first, stop, roi_mask, cal, progress, timer, folder, scale)
    if not has_video:
        transforms = [identity_transform(i) for i in range(first, stop)]
    else:
        transforms, samples, valid = _register(flight, video, info, first, stop, progress, cal)
    timer.add("register", t0)
    if not transforms:
        raise InputError(f"{video}: no frames between start and end of {flight.field_path}")
    t0 = time.perf_counter()
    if imported is not None:
        tracked = _imported_tracks(imported, transforms, first, flight.tracks.space)
    else:
        background = background_image(flight, samples, valid)
        del samples, valid
        timer.add("background", t0)
        t0 = time.perf_counter()
        tracked = _detect_and_track(
            flight, video, info, transforms, background, roi_mask, first, stop, progress, cal, folder.cache
        )
    timer.add("detect+track", t0)
    return transforms, tracked


def _reduced_track_flight(
    flight: Flight,
    video: Path,
    info: VideoInfo,
    first: int,
    stop: int,
    roi_mask: np.ndarray | None,
    cal: Calibration,
    progress: Progress,
    timer: _Timer,
    folder: BuildFolder,
    scale: float,
) -> tuple[list[FrameTransform], TrackedBoxes]:
    """:func:`_track_flight` for the built-in detector at a processing ``scale`` below 1.

    The background comes from a sparse first pass
    (:func:`_background_samples`); then one pass decodes every frame,
    scaled while decoding, and registers, detects and tracks it. Detections
    in the detection cache are reused (the pass then only registers). The
    ``register`` and ``detect+track`` timings are the time spent in each
    (they overlap in wall time, and decoding is in neither).
    """
    t0 = time.perf_counter()
    size = (info.width, info.height)
    det_size = _scaled_size(info, scale)
    st = flight.settings.stabilization
    reg_size = _registration_size(flight, info)
    ref = reference_image(flight, video, reg_size) if st.enabled else None
    samples, valid = _background_samples(flight, video, info, first, stop, det_size, ref)
    background = background_image(flight, samples, valid)
    del samples, valid
    timer.add("background", t0)
    registrar = None if ref is None else _registrar(flight, info, ref, reduced=True)
    cache, key, settings = _detection_cache(flight, video, first, stop, folder.cache)
    hit = cache.load(key) if cache is not None else None
    if hit is not None and len(hit) != stop - first:
        hit = None
    detector = None if hit is not None else _ScaledDetector(flight, info, background, roi_mask, cal)
    views = [View(*reg_size, "gray")] if registrar is not None else []
    if detector is not None:
        views.append(View(*det_size, "bgr24"))
    S = _scale_matrix(det_size, size)
    transforms: list[FrameTransform] = []
    done: list[Detections] = []
    spent = {"register": 0.0, "detect+track": 0.0}

    def registered() -> Iterator[tuple[int, FrameTransform, np.ndarray | None]]:
        frames = prefetch(iter_frame_views(video, views, first, stop), _PREFETCH) if views else (
            (i, []) for i in range(first, stop)
        )
        for i, arrays in frames:
            t = time.perf_counter()
            tr = registrar.register(arrays[0], i) if registrar is not None else identity_transform(i)
            spent["register"] += time.perf_counter() - t
            yield i, tr, arrays[-1] if detector is not None else None

    def detections() -> Iterator[tuple[Detections, None]]:
        # Decoding, registration and detection + tracking run in three threads,
        # each in frame order (the results do not depend on the overlap).
        for k, (i, tr, img) in enumerate(prefetch(registered(), _PREFETCH)):
            transforms.append(tr)
            t = time.perf_counter()
            if detector is not None:
                dets = detector.detect(_warp_scaled(img, tr, S, det_size), i, _valid_mask_scaled(tr, S, det_size))
                done.append(dets)
            else:
                dets = hit[k]
            yield dets, None
            spent["detect+track"] += time.perf_counter() - t

    tracked = _track_detections(flight, detections(), transforms, first, stop - first, progress, cal)
    if not transforms:
        raise InputError(f"{video}: no frames between start and end of {flight.field_path}")
    _check_registration(flight, video, transforms)
    if cache is not None and detector is not None:
        cache.store(key, done, settings)
    for stage, t in spent.items():
        timer.timings[stage] = round(timer.timings.get(stage, 0.0) + t, 4)
    return transforms, tracked


def _registration_size(flight: Flight, info: VideoInfo) -> tuple[int, int]:
    """Size of the grey pictures that registration works on (``stabilization.max_width_px`` wide at most)."""
    return _scaled_size(info, min(1.0, flight.settings.stabilization.max_width_px / float(info.width)))


def _registrar(flight: Flight, info: VideoInfo, reference: np.ndarray, reduced: bool = False) -> Registrar:
    """The flight's registrar, from its reference frame: full-resolution BGR, or
    (``reduced``) grey at :func:`_registration_size`, as the frames it will be given."""
    st = flight.settings.stabilization
    mask = _roi_mask(flight, info) if st.features_in_roi else None
    limits = RegistrationLimits(st.min_inliers, st.max_error_px, st.min_coverage)
    return Registrar(
        reference, st.max_width_px, st.max_features, st.ransac_px, mask=mask, limits=limits,
        reference_index=flight.reference_frame, label=f"{flight.field_path} ({flight.id})",
        full_size=(info.width, info.height) if reduced else None,
    )


def _background_samples(
    flight: Flight,
    video: Path,
    info: VideoInfo,
    first: int,
    stop: int,
    det_size: tuple[int, int],
    reference: np.ndarray | None = None,
) -> tuple[list[np.ndarray], list[np.ndarray | None]]:
    """``background_frames`` frames spread over the flight, warped into the reference frame reduced to ``det_size``,
    and for each the mask of what it shows there (None: all of it).

    Only the frames the codec decodes cheaply are looked at (B-frames
    skipped, see :func:`dtdata.video.iter_sparse_frames`): for each evenly
    spaced wanted frame, the first such frame at or after it. Where they are
    too sparse for ``background_frames`` distinct samples (a short clip),
    a denser level is decoded. The samples are registered to the
    reference in order with their own registrar (at the registration's
    resolution, from ``reference``, the grey reference frame at
    :func:`_registration_size`, decoded here when not given); a sample whose
    registration fails is left out.
    """
    st = flight.settings.stabilization
    total = stop - first
    n = min(flight.settings.detector.background_frames, max(total, 1))
    wanted = np.linspace(first, first + max(total, 1) - 1, n).round().astype(int)
    reg_size = _registration_size(flight, info)
    if st.enabled and reference is None:
        reference = reference_image(flight, video, reg_size)
    S = _scale_matrix(det_size, (info.width, info.height))
    colour, grey = View(*det_size, "bgr24"), View(*reg_size, "gray")
    samples: list[np.ndarray] = []
    valid: list[np.ndarray | None] = []
    # A level that keeps every 4th (BIDIR) or 2nd (NONREF) frame of typical
    # H.264 is tried only where that leaves enough frames, with a margin.
    levels = [lv for lv, every in zip(SKIP_LEVELS, (4, 2, 1), strict=True) if every == 1 or total / every >= 1.25 * n]
    for skip in levels:
        registrar = _registrar(flight, info, reference, reduced=True) if st.enabled else None
        samples, valid, picked, k = [], [], 0, 0
        for i, frame in iter_sparse_frames(video, first, stop, skip):
            if k >= n or i < wanted[k]:
                continue
            picked += 1
            while k < n and wanted[k] <= i:
                k += 1
            t = registrar.register(to_view(frame, grey), i) if registrar is not None else identity_transform(i)
            if t.ok:
                samples.append(_warp_scaled(to_view(frame, colour), t, S, det_size))
                valid.append(_valid_mask_scaled(t, S, det_size))
        if picked >= n:
            break
    if not samples:
        raise InputError(
            f"{video}: none of the frames sampled for the background of {flight.field_path} "
            f"({flight.id}) could be registered to reference frame {flight.reference_frame}"
        )
    return samples, valid


def background_image(flight: Flight, samples: list[np.ndarray], valid: list[np.ndarray | None]) -> np.ndarray:
    """The flight's background (``detector.background``: modal or median) from its samples and their masks."""
    if flight.settings.detector.background == "median":
        return median_background(samples, valid)
    return modal_background(samples, valid=valid)


def _tracking_key(flight: Flight, video: Path, folder: BuildFolder) -> str:
    """Hash of what registration, detection and tracking depend on."""
    settings = flight.settings.to_dict()
    parts = {
        "dtdata": code_version(),
        "video": file_sha256(video, folder.cache),
        "window": [flight.start, flight.end, flight.reference_frame],
        "roi": flight.roi,
        "view": flight.view,
        "altitude": flight.altitude,
        # Trackers may gate in metres: the calibration counts too.
        "gcps": [dataclasses.asdict(g) for g in flight.gcps],
        "settings": {k: v for k, v in settings.items() if k not in ("smoothing", "anchor")},
        "tracks": None if flight.tracks is None else dataclasses.asdict(flight.tracks),
        "frame": [flight.frame_size, flight.fps],
    }
    return hashlib.sha256(json.dumps(parts, sort_keys=True, default=str).encode()).hexdigest()


def _write_calibration(
    cal: Calibration, report: dict[str, Any], folder: Path, ref_image: np.ndarray | None, roi: Any
) -> None:
    """calibration.json and, with a reference picture, calibration.png (GCPs, residual arrows)."""
    write_json_atomic(folder / "calibration.json", report)
    if ref_image is not None:
        write_report_png(folder / "calibration.png", ref_image, report, cal, roi)


def _picture_sampler(image: np.ndarray, cal: Calibration) -> PictureSampler:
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


def _add_geo(tracks: pd.DataFrame, flight: Flight) -> pd.DataFrame:
    """Latitude and longitude of every row when the GCPs were given as latitude/longitude."""
    if flight.geo is None or not len(tracks):
        return tracks
    lat, lon = flight.geo.to_geo(tracks[["xCenter", "yCenter"]].to_numpy())
    return tracks.assign(latitude=lat, longitude=lon)


def _read_tracks(flight: Flight) -> Any:
    """The flight's imported tracks (every row must carry a track id)."""
    from dtdata.formats.detections import read_boxes

    t = flight.tracks
    assert t is not None
    rows = read_boxes(t.path, t.format, flight.frame_size)
    if len(rows) and (rows.track_id < 0).any():
        raise InputError(
            f"{t.path}: {int((rows.track_id < 0).sum())} rows have no track id; "
            f"{flight.field_path}.tracks expects tracks (use detector: {{name: file}} for detections)"
        )
    return rows


def _tracks_info(flight: Flight, rows: Any) -> VideoInfo:
    """A stand-in for the video of a flight of imported tracks: size and rate from the recipe."""
    assert flight.frame_size is not None and flight.fps is not None and flight.tracks is not None
    n = int(rows.frame.max()) + 1 if len(rows) else 0
    w, h = flight.frame_size
    return VideoInfo(path=flight.tracks.path, width=w, height=h, fps=flight.fps, num_frames=n, codec="none")


def _imported_tracks(rows: Any, transforms: list[FrameTransform], first: int, space: str) -> TrackedBoxes:
    """Imported track rows inside the frame range, in reference and frame pixels."""
    stop = first + len(transforms)
    sel = (rows.frame >= first) & (rows.frame < stop)
    frames, ids, boxes = rows.frame[sel], rows.track_id[sel], rows.boxes[sel]
    other = np.empty_like(boxes)
    for k, (f, b) in enumerate(zip(frames, boxes, strict=True)):
        H = transforms[f - first].H
        # frame -> reference uses H, reference -> frame its inverse (as _box_to_frame does).
        other[k] = _box_to_frame(b, np.linalg.inv(H)) if space == "frame" else _box_to_frame(b, H)
    boxes_ref, boxes_frame = (other, boxes) if space == "frame" else (boxes, other)
    order = np.lexsort((frames, ids))
    return TrackedBoxes(frames[order], ids[order], boxes_ref[order], boxes_frame[order], rows.scores[sel][order])


def _add_position_std(tracks: pd.DataFrame, cal: Calibration, transforms: list[FrameTransform]) -> pd.DataFrame:
    """positionStd of every row: calibration and registration uncertainty (see dtdata.uncertainty)."""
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


def _resolve_video(flight: Flight, folder: BuildFolder, progress: Progress) -> tuple[Flight, Path, Path | None]:
    """The flight's video; a synthetic flight is rendered (once) into the cache."""
    if flight.synthetic is None:
        assert flight.video is not None
        return flight, flight.video, flight.truth
    from dtdata.synth import render_flight

    spec = flight.synthetic
    key = hashlib.sha256(json.dumps(spec.to_dict(), sort_keys=True).encode()).hexdigest()[:12]
    cache = folder.cache / "synth" / f"{flight.id}-{key}"
    done = cache / "done.json"
    if not done.is_file():
        tmp = cache.with_name(cache.name + ".tmp")
        shutil.rmtree(tmp, ignore_errors=True)
        tmp.parent.mkdir(parents=True, exist_ok=True)
        res = render_flight(
            spec, tmp, progress=lambda d, t: progress(flight.id, "synthesize", d, t), flight_id=flight.id
        )
        gcps = [{"pixel": list(p), "world": list(w)} for p, w in res.gcps]
        write_json_atomic(tmp / "done.json", {"gcps": gcps})
        shutil.rmtree(cache, ignore_errors=True)
        tmp.rename(cache)
    gcp_data = json.loads(done.read_text())["gcps"]
    if not flight.gcps:
        from dtdata.recipe import GCP

        gcps = tuple(GCP(pixel=tuple(g["pixel"]), world=tuple(g["world"])) for g in gcp_data)
        flight = dataclasses.replace(flight, gcps=gcps)
    truth = flight.truth or cache / "truth.parquet"
    return flight, cache / "video.mp4", truth


def _frame_range(flight: Flight, info: VideoInfo) -> tuple[int, int]:
    n = info.num_frames or 10**9
    first = int(round((flight.start or 0.0) * info.fps))
    stop = n if flight.end is None else min(n, int(round(flight.end * info.fps)))
    if first >= n:
        raise InputError(
            f"{flight.field_path}.start: {flight.start} s is past the end of {info.path} "
            f"({info.duration:.2f} s)"
        )
    return first, stop


def _roi_mask(flight: Flight, info: VideoInfo) -> np.ndarray | None:
    if flight.roi is None:
        return None
    mask = np.zeros((info.height, info.width), np.uint8)
    cv2.fillPoly(mask, [np.round(np.array(flight.roi)).astype(np.int32)], 255)
    return mask


def detection_scale(flight: Flight, info: VideoInfo, cal: Calibration | None) -> float:
    """The processing scale of the flight's built-in detector (``detector.scale``).

    ``auto`` is the largest reduction at which a 4.5 m car still spans
    ``_AUTO_CAR_PX`` pixels at the coarsest place of the picture (inside the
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
    mpp = _coarsest_metres_per_px(flight, info, cal)
    if not np.isfinite(mpp) or mpp <= 0:
        return 1.0
    raw = _AUTO_CAR_PX * mpp / _CAR_LENGTH_M
    scale = float(np.ceil(raw * _SCALE_STEPS) / _SCALE_STEPS)
    return 1.0 if scale > 1.0 - 1.0 / _SCALE_STEPS else scale


def _coarsest_metres_per_px(flight: Flight, info: VideoInfo, cal: Calibration) -> float:
    """Largest ground size of one reference pixel (m, square root of its area) over a grid of the picture."""
    xs = np.linspace(0.5, info.width - 1.5, 13)
    ys = np.linspace(0.5, info.height - 1.5, 13)
    p = np.stack(np.meshgrid(xs, ys), -1).reshape(-1, 2)
    if flight.roi is not None:
        roi = np.array(flight.roi, np.float32).reshape(-1, 1, 2)
        inside = np.array([cv2.pointPolygonTest(roi, (float(x), float(y)), False) >= 0 for x, y in p])
        p = p[inside] if inside.any() else p
    mpp = metres_per_px(cal.to_ground, p)
    return float(mpp.max()) if np.all(np.isfinite(mpp)) else float("inf")


def _scaled_size(info: VideoInfo, scale: float) -> tuple[int, int]:
    """Frame size at a processing scale (width, height), at least 16 px each."""
    return max(16, int(round(info.width * scale))), max(16, int(round(info.height * scale)))


def _scale_matrix(small: tuple[int, int], full: tuple[int, int]) -> np.ndarray:
    """Full-resolution pixels -> pixels of a reduced picture (pixel centres kept aligned)."""
    sx, sy = small[0] / full[0], small[1] / full[1]
    return np.array([[sx, 0.0, (sx - 1.0) / 2.0], [0.0, sy, (sy - 1.0) / 2.0], [0.0, 0.0, 1.0]])


def _register(
    flight: Flight,
    video: Path,
    info: VideoInfo,
    first: int,
    stop: int,
    progress: Progress,
    cal: Calibration | None = None,
) -> tuple[list[FrameTransform], list[np.ndarray], list[np.ndarray | None]]:
    """Pass 1: frame-to-reference transforms, background samples (in reference pixels) and their masks.

    The samples are at the detector's processing scale
    (:func:`detection_scale`; ``cal`` is needed for ``auto``): at scale 1
    every frame is decoded to full-resolution BGR; below 1 each frame is
    scaled to grey at the registration's resolution while decoding, and the
    samples come from :func:`_background_samples`, as in the build.
    """
    st = flight.settings.stabilization
    total = stop - first
    n_samples = min(flight.settings.detector.background_frames, max(total, 1))
    wanted = set(np.linspace(first, first + max(total, 1) - 1, n_samples).round().astype(int).tolist())
    size = (info.width, info.height)
    scale = detection_scale(flight, info, cal)
    reduced = scale < 1.0
    transforms: list[FrameTransform] = []
    samples: list[np.ndarray] = []
    valid: list[np.ndarray | None] = []
    frames: Iterator[tuple[int, Any]]
    if reduced:
        reg_size = _registration_size(flight, info)
        ref = reference_image(flight, video, reg_size) if st.enabled else None
        registrar = None if ref is None else _registrar(flight, info, ref, reduced=True)
        # The background samples exactly as the build takes them (a sparse pass).
        samples, valid = _background_samples(flight, video, info, first, stop, _scaled_size(info, scale), ref)
        views = [View(*reg_size, "gray")] if registrar is not None else []
        frames = ((i, v[0] if v else None) for i, v in prefetch(iter_frame_views(video, views, first, stop), _PREFETCH))
    else:
        registrar = _registrar(flight, info, reference_image(flight, video)) if st.enabled else None
        frames = prefetch(iter_frames(video, first, stop), _PREFETCH)
    for i, img in frames:
        t = registrar.register(img, i) if registrar else identity_transform(i)
        transforms.append(t)
        if not reduced and i in wanted:
            samples.append(_warp(img, t, size))
            valid.append(_valid_mask(t, size))
        if len(transforms) % 25 == 0:
            progress(flight.id, "register", len(transforms), total)
    progress(flight.id, "register", len(transforms), total)
    _check_registration(flight, video, transforms)
    return transforms, samples, valid


def _check_registration(flight: Flight, video: Path, transforms: list[FrameTransform]) -> None:
    """Stop when most frames could not be registered: the tables would be mostly wrong."""
    bad = [t.frame for t in transforms if not t.ok]
    limit = flight.settings.stabilization.max_degraded_fraction
    if transforms and len(bad) > limit * len(transforms):
        shown = ", ".join(str(f) for f in bad[:8]) + (", ..." if len(bad) > 8 else "")
        raise InputError(
            f"{flight.field_path} ({flight.id}): {len(bad)} of {len(transforms)} frames of {video} "
            f"cannot be registered to reference frame {flight.reference_frame} (frames {shown}); "
            f"expected at most {limit:.0%}. Pick a sharper reference_frame, a roi with static "
            "texture, or set stabilization.features_in_roi: false"
        )
    if bad:
        log.warning(
            "%s: %d of %d frames could not be registered and are flagged (first: frame %d)",
            flight.id, len(bad), len(transforms), bad[0],
        )


def _warp(img: np.ndarray, t: FrameTransform, size: tuple[int, int]) -> np.ndarray:
    if np.allclose(t.H, np.eye(3)):
        return img
    return cv2.warpPerspective(img, t.H, size, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


def _warp_scaled(img: np.ndarray, t: FrameTransform, S: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """A frame already reduced by ``S`` warped into the reference frame reduced by ``S``."""
    if np.allclose(t.H, np.eye(3)):
        return img
    M = S @ t.H @ np.linalg.inv(S)
    return cv2.warpPerspective(img, M, size, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


def _valid_mask_scaled(t: FrameTransform, S: np.ndarray, size: tuple[int, int]) -> np.ndarray | None:
    """:func:`_valid_mask` of a frame reduced by ``S``."""
    if np.allclose(t.H, np.eye(3)):
        return None
    return _valid_mask(FrameTransform(t.frame, S @ t.H @ np.linalg.inv(S), t.inliers, t.error_px, t.ok), size)


@functools.lru_cache(maxsize=4)
def _ones(size: tuple[int, int]) -> np.ndarray:
    """A read-only all-255 uint8 picture of ``size`` (width, height), made once per size."""
    ones = np.full((size[1], size[0]), 255, np.uint8)
    ones.flags.writeable = False
    return ones


def _valid_mask(t: FrameTransform, size: tuple[int, int]) -> np.ndarray | None:
    if np.allclose(t.H, np.eye(3)):
        return None
    m = cv2.warpPerspective(_ones(size), t.H, size, flags=cv2.INTER_NEAREST, borderValue=0)
    return cv2.erode(m, np.ones((5, 5), np.uint8))


def _make_detector(
    flight: Flight, info: VideoInfo, background: np.ndarray, roi_mask: np.ndarray | None, cal: Calibration | None
) -> Any:
    """The flight's detector: the built-in one (with its metric scale from the
    calibration), an ONNX model, or imported detections."""
    d = flight.settings.detector
    if d.name == "onnx":
        try:
            return registry.resolve("detector", "onnx")(
                d.model,
                class_map=d.class_map,
                class_names=d.class_names,
                score_threshold=d.score_threshold,
                iou_threshold=d.nms_iou,
                tile_size=d.tile_size,
                tile_overlap=d.tile_overlap,
            )
        except RecipeError as exc:
            raise RecipeError(f"{flight.field_path}.detector.{exc}") from None
    if d.name == "file":
        return registry.resolve("detector", "file")(d.path, d.format, (info.width, info.height), d.space)
    small = (background.shape[1], background.shape[0])
    if small != (info.width, info.height):
        return _ScaledDetector(flight, info, background, roi_mask, cal)
    return _motion_detector(flight, info, background, roi_mask, cal)


def _motion_detector(
    flight: Flight,
    info: VideoInfo,
    background: np.ndarray,
    roi_mask: np.ndarray | None,
    cal: Calibration | None,
    S: np.ndarray | None = None,
) -> MotionDetector:
    """The built-in detector of a flight on reference pixels, or on reference
    pixels reduced by the scale matrix ``S`` (see :func:`_scale_matrix`).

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
    return MotionDetector(
        background,
        d.threshold,
        min_area,
        d.max_area_fraction,
        kernel,
        roi,
        to_ground=to_ground,
        min_area_m2=d.min_area_m2,
        max_vehicle_width_m=d.max_vehicle_width_m,
        max_car_length_m=d.max_car_length_m,
        update_seconds=d.update_seconds,
        fps=info.fps,
        shadow_ratio=(d.shadow_low, d.shadow_high) if d.shadow_suppression else None,
        hold_frames=int(round(d.hold_seconds * info.fps)),
        low_threshold=d.low_threshold,
        colour_cut=flight.view == "top-down",
        silhouettes=silhouettes,
    )


def _odd_kernel(size_px: float) -> int:
    """The odd kernel size nearest to ``size_px`` (at least 1): an even one would shift the blobs by half a pixel."""
    return max(1, 2 * int(round((size_px - 1.0) / 2.0)) + 1)


class _ScaledDetector:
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
        self.S = _scale_matrix(self.size, (info.width, info.height))
        self._sx, self._sy = float(self.S[0, 0]), float(self.S[1, 1])
        self.detector = _motion_detector(flight, info, background, roi_mask, cal, self.S)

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
    background: np.ndarray,
    roi_mask: np.ndarray | None,
    first: int,
    cal: Calibration | None = None,
) -> Iterator[tuple[int, Detections]]:
    """Detections of every frame in reference pixels, as ``(frame index, Detections)``.

    Frames are decoded one at a time, warped into the reference frame with
    their transform and given to the flight's detector.
    """
    detector = _make_detector(flight, info, background, roi_mask, cal)
    if flight.settings.detector.name == "file":
        # Imported boxes: no decoding; frame boxes are mapped into the reference frame.
        for k, t in enumerate(transforms):
            dets = detector.detect(None, first + k)
            yield first + k, _dets_to_reference(dets, t)
        return
    for i, dets, _ in _detect_frames(detector, video, info, transforms, first):
        yield i, dets


def _detect_frames(
    detector: Any, video: Path, info: VideoInfo, transforms: list[FrameTransform], first: int
) -> Iterator[tuple[int, Detections, np.ndarray]]:
    """Decode each frame, warp it into the reference frame, detect: ``(index, detections, warped frame)``.

    A detector at a processing scale below 1 (:class:`_ScaledDetector`) gets
    frames scaled while decoding and warped into the reduced reference frame.
    """
    size = (info.width, info.height)
    stop = first + len(transforms)
    if isinstance(detector, _ScaledDetector):
        small, S = detector.size, detector.S
        for i, (img,) in prefetch(iter_frame_views(video, [View(*small, "bgr24")], first, stop), _PREFETCH):
            t = transforms[i - first]
            ref = _warp_scaled(img, t, S, small)
            yield i, detector.detect(ref, i, _valid_mask_scaled(t, S, small)), ref
        return
    for i, img in prefetch(iter_frames(video, first, stop), _PREFETCH):
        t = transforms[i - first]
        ref = _warp(img, t, size)
        yield i, detector.detect(ref, i, _valid_mask(t, size)), ref


def _detection_cache(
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
    if d.name == "onnx" and d.model:
        settings["model_sha256"] = file_sha256(Path(d.model), cache_dir) if Path(d.model).is_file() else None
    return DetectionCache(cache_dir, flight.id), cache_key(file_sha256(video, cache_dir), settings), settings


def _cached_detections(
    flight: Flight,
    video: Path,
    info: VideoInfo,
    transforms: list[FrameTransform],
    background: np.ndarray,
    roi_mask: np.ndarray | None,
    first: int,
    cal: Calibration | None,
    cache_dir: Path | None,
) -> Iterator[tuple[int, Detections]]:
    """:func:`iter_detections` through the HDF5 detection cache of the recording."""
    cache, key, settings = _detection_cache(flight, video, first, first + len(transforms), cache_dir)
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


def _dets_to_reference(dets: Detections, t: FrameTransform) -> Detections:
    if dets.space == "reference" or len(dets) == 0:
        return dataclasses.replace(dets, space="reference")
    boxes = np.array([_box_to_frame(b, np.linalg.inv(t.H)) for b in dets.boxes])
    return dataclasses.replace(dets, boxes=boxes, space="reference", oriented=None)


def _detect_and_track(
    flight: Flight,
    video: Path,
    info: VideoInfo,
    transforms: list[FrameTransform],
    background: np.ndarray,
    roi_mask: np.ndarray | None,
    first: int,
    stop: int,
    progress: Progress,
    cal: Calibration | None = None,
    cache_dir: Path | None = None,
) -> TrackedBoxes:
    """Pass 2: detect in reference pixels (or read them from the cache), track,
    map boxes back to frame pixels.

    An appearance tracker (``deepsort``) also gets each frame warped into the
    reference frame; then detections are computed alongside, not read from
    the detection cache.
    """
    if flight.settings.tracker.name == "deepsort" and flight.settings.detector.name != "file":
        detector = _make_detector(flight, info, background, roi_mask, cal)
        pairs: Iterator[tuple[Detections, np.ndarray | None]] = (
            (dets, ref) for _, dets, ref in _detect_frames(detector, video, info, transforms, first)
        )
    else:
        pairs = (
            (dets, None)
            for _, dets in _cached_detections(flight, video, info, transforms, background, roi_mask, first, cal, cache_dir)
        )
    return _track_detections(flight, pairs, transforms, first, len(transforms), progress, cal)


def _track_detections(
    flight: Flight,
    pairs: Iterator[tuple[Detections, np.ndarray | None]],
    transforms: list[FrameTransform],
    first: int,
    total: int,
    progress: Progress,
    cal: Calibration | None,
) -> TrackedBoxes:
    """Track ``(detections, warped frame or None)`` of consecutive frames; boxes in reference and frame pixels.

    ``transforms`` must hold every frame's transform once ``pairs`` is used up.
    """
    tracker = _make_tracker(flight, cal.to_ground if cal is not None else None)
    rows: list[tuple[int, int, np.ndarray, float]] = []
    for n, (dets, image) in enumerate(pairs):
        rows.extend(tracker.update(dets, image=image))
        if (n + 1) % 25 == 0:
            progress(flight.id, "detect+track", n + 1, total)
    progress(flight.id, "detect+track", total, total)
    if not rows:
        empty = np.zeros((0, 4))
        return TrackedBoxes(np.zeros(0), np.zeros(0), empty, empty, np.zeros(0))
    frames = np.array([r[0] for r in rows])
    ids = np.array([r[1] for r in rows])
    boxes_ref = np.array([r[2] for r in rows])
    boxes_frame = np.empty_like(boxes_ref)
    for k, (f, box) in enumerate(zip(frames, boxes_ref, strict=True)):
        boxes_frame[k] = _box_to_frame(box, transforms[f - first].H)
    order = np.lexsort((frames, ids))
    return TrackedBoxes(
        frames[order], ids[order], boxes_ref[order], boxes_frame[order], np.array([r[3] for r in rows])[order]
    )


def _make_tracker(flight: Flight, to_ground: Callable[[np.ndarray], np.ndarray] | None) -> Any:
    """A fresh tracker (ids from 1) for this flight, from its recipe settings."""
    from dtdata.track import make_tracker

    tr = flight.settings.tracker
    return make_tracker(tr.name, tr.params(), to_ground=to_ground)


def _box_to_frame(box: np.ndarray, H: np.ndarray) -> np.ndarray:
    corners = np.array([[box[0], box[1]], [box[2], box[1]], [box[2], box[3]], [box[0], box[3]]])
    p = cv2.perspectiveTransform(corners.reshape(-1, 1, 2), np.linalg.inv(H)).reshape(-1, 2)
    return np.array([p[:, 0].min(), p[:, 1].min(), p[:, 0].max(), p[:, 1].max()])


def _cut_by_border(boxes_frame: np.ndarray, info: VideoInfo, exact: bool = False) -> np.ndarray:
    """True for boxes that touch the frame border: the vehicle is only partly in view.

    A detector's box near the border is judged with a margin (its edge may
    miss the border by a few pixels although the vehicle is cut); ``exact``
    boxes (imported tracks: labelled or tracked elsewhere) are cut only where
    they reach the first or last pixel row or column.
    """
    b = boxes_frame
    if exact:
        m = _EXACT_BORDER_PX
        w, h = info.width - 1, info.height - 1
        return (b[:, 0] <= m) | (b[:, 1] <= m) | (b[:, 2] >= w - m) | (b[:, 3] >= h - m)
    m = max(_BORDER_MARGIN_PX, _BORDER_MARGIN_FRACTION * max(info.width, info.height))
    return (b[:, 0] <= m) | (b[:, 1] <= m) | (b[:, 2] >= info.width - m) | (b[:, 3] >= info.height - m)


def _kinematics(
    flight: Flight,
    tracked: TrackedBoxes,
    cal: Calibration,
    info: VideoInfo,
    first: int,
    transforms: list[FrameTransform],
    camera: CameraGeometry | None = None,
    exact_boxes: bool = False,
) -> list[TrackInput]:
    """Per track: ground anchor -> smoothed kinematics, size estimate, final id.

    Boxes cut by the frame border do not measure where the vehicle is (the
    visible part moves at a different speed), so they are left out; a track
    spans its first to its last whole box. ``exact_boxes`` (imported tracks)
    trusts every box that does not reach the frame edge: no margin, no
    settling run, and no minimum track length.
    """
    fps = info.fps
    sm, tr = flight.settings.smoothing, flight.settings.tracker
    cut = _cut_by_border(tracked.boxes_frame, info, exact=exact_boxes)
    whole = ~cut
    degraded_frames = np.array([not t.ok for t in transforms])
    nadir = np.array([(info.width - 1) / 2.0, (info.height - 1) / 2.0])
    # Seen obliquely, a box whose bottom edge reaches into a nearer vehicle's box holds a strip of it.
    below = _reaches_below(tracked) if flight.view == "oblique" else np.zeros(len(tracked.frame), bool)
    out: list[TrackInput] = []
    ids = np.unique(tracked.track_id)
    # Final ids follow the order in which tracks first appear.
    by_first = sorted(ids, key=lambda i: (tracked.frame[tracked.track_id == i].min(), i))
    next_id = 1
    measured = []
    for tid in by_first:
        sel = _settled(tracked.track_id == tid, whole, run=1 if exact_boxes else _SETTLED_RUN)
        # A short track from the tracker is likely spurious; an imported one is
        # kept whole, down to a single box in view.
        if sel.sum() < (1 if exact_boxes else tr.min_track_frames):
            continue
        frames = tracked.frame[sel] - first
        ground, boxes_ref, fitted, noise = _ground_points(
            flight, tracked.boxes_ref[sel], frames, cal, camera, nadir, fps, below[sel]
        )
        measured.append((tid, sel, frames, ground, boxes_ref, fitted, noise))
    # Sideways is measured across the road's direction (a track that is mostly a lane change has its own tilted).
    axis = travel_axis([m[3] for m in measured])
    for tid, sel, frames, ground, boxes_ref, fitted, noise in measured:
        kin = smooth_track(
            frames, ground, fps, sm.method, sm.position_noise_m, sm.jerk_std, sm.window, sm.outlier_m, noise,
            lateral_jerk_std=sm.lateral_jerk_std, travel_axis=axis,
        )
        n = len(kin.frames)
        pos = frames - kin.frames[0]
        boxes = np.full((n, 4), np.nan)
        boxes[pos] = tracked.boxes_frame[sel]
        # Cut boxes are not measurements, but inside the track's span they
        # still show where the vehicle is in the video.
        in_span = (tracked.track_id == tid) & cut
        span_frames = tracked.frame[in_span] - first
        inside = (span_frames >= kin.frames[0]) & (span_frames <= kin.frames[-1])
        at_border = np.zeros(n, bool)
        at_border[span_frames[inside] - kin.frames[0]] = True
        anchor_ref = cal.to_image(np.stack([kin.x, kin.y], 1))
        along, across = _box_sizes(boxes_ref, cal, kin.heading[pos])
        if fitted is not None:
            length, width, fitted_class = fitted
        else:
            length, width = float(max(np.median(along), np.median(across))), float(min(np.median(along), np.median(across)))
            fitted_class = None
        degraded = degraded_frames[kin.frames]
        switch, unstable = _track_suspicions(
            ground, np.stack([kin.x[pos], kin.y[pos]], 1), along, across, classify_size(length, width)
        )
        out.append(
            TrackInput(
                next_id, kin, boxes, anchor_ref, length, width, at_border, degraded,
                id_switch=switch, class_unstable=unstable, vehicle_class=fitted_class,
            )
        )
        next_id += 1
    return out


def _resolved_anchor(flight: Flight) -> str:
    """The anchor rule of a flight: ``auto`` is ``footprint`` (the most accurate in either view)."""
    anchor = flight.settings.anchor
    return "footprint" if anchor == "auto" else anchor


def _ground_points(
    flight: Flight,
    boxes_ref: np.ndarray,
    frames: np.ndarray,
    cal: Calibration,
    camera: CameraGeometry | None,
    nadir: np.ndarray,
    fps: float,
    reaches_below: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, tuple[float, float, str | None] | None, np.ndarray | None]:
    """Ground positions of one track's boxes by the flight's anchor rule.

    ``reaches_below`` marks the boxes whose bottom edge reaches into a
    nearer vehicle's box (see :func:`_resolve_edges`). Returns the ground
    points (N, 2), the boxes to measure the size from (footprints of the
    cuboid parallax for a top-down ``center``), and for ``footprint`` the
    fitted (length, width, class: None to class by that size) and each
    position's noise (None otherwise).
    """
    anchor = _resolved_anchor(flight)
    if anchor == "footprint" and camera is not None:
        sm = flight.settings.smoothing
        corners = np.stack([boxes_ref[:, [0, 1]], boxes_ref[:, [2, 1]], boxes_ref[:, [2, 3]], boxes_ref[:, [0, 3]]], 1)
        u = cal.undistort(corners.reshape(-1, 2)).reshape(-1, 4, 2)
        boxes_u = np.c_[u[..., 0].min(1), u[..., 1].min(1), u[..., 0].max(1), u[..., 1].max(1)]
        start = cal.to_ground(box_anchor(boxes_ref, "center", flight.view))
        # Heading from a first smoothing of the box centres (a rough track is enough).
        kin0 = smooth_track(frames, start, fps, sm.method, sm.position_noise_m, sm.jerk_std, sm.window)
        heading = kin0.heading[frames - kin0.frames[0]]
        prior = np.tile(VEHICLE_DIMS_M["unknown"], (len(frames), 1))
        # First measure the size with a loose prior, then fit with the class's.
        xy, dims = footprint_centres(camera, boxes_u, heading, prior, start, prior_sd=(0.5, 0.6, 0.6))
        length, width = (float(v) for v in np.median(dims[:, :2], axis=0))
        cls: str | None = classify_size(length, width)
        if flight.view == "oblique":
            cls, fits = fit_class(camera, boxes_u, heading, xy, cls)
        else:
            # Seen from above, height hardly shows in a box, and the blob's margin
            # (top-down boxes keep it) makes a car fit a van's priors better:
            # the class stays the one of the fitted size.
            fits = footprint_candidates(camera, boxes_u, heading, np.tile(VEHICLE_DIMS_M[cls], (len(frames), 1)), xy)
            cls = None
        xy, dims = _resolve_edges(fits, reaches_below, boxes_ref, frames)
        xy, dims = _resolve_lengths(camera, boxes_u, boxes_ref, frames, heading, xy, dims)
        length, width = (float(v) for v in np.median(dims[:, :2], axis=0))
        return xy, boxes_ref, (length, width, cls), _size_noise(dims, sm.position_noise_m)
    plain = "center" if anchor == "footprint" else anchor
    anchors = box_anchor(boxes_ref, plain, flight.view)
    if flight.view == "top-down" and plain == "center":
        # Roofs sit farther from the nadir than footprints: undo the parallax
        # with the height typical of the vehicle's class.
        length, width = _size_on_ground(boxes_ref, cal, None)
        height = CLASS_HEIGHT_M[classify_size(length, width)]
        boxes_ref = top_down_footprint(boxes_ref, nadir, height, flight.altitude)
        anchors = box_anchor(boxes_ref, "center", flight.view)
    return cal.to_ground(anchors), boxes_ref, None, None


# A doubtful box's edge is left out when this far (px) from where the track's whole boxes put it.
_EDGE_OFF_PX = 2.0
# A box whose fitted length exceeds its track's usual length by this much (m, or share of
# that length) may hold a neighbour's piece at one end (_resolve_lengths); fitted lengths
# within _SAME_LENGTH_M of each other count as the same length.
_LONG_BY_M = 1.0
_LONG_BY_SHARE = 0.15
_SAME_LENGTH_M = 0.25
# ... if it is this much wider in the picture (px, or share) than the track's boxes of the
# usual length predict; its refit is kept when it leaves at most this misfit (an edge 3 px off).
_WIDER_BY_PX = 6.0
_WIDER_BY_SHARE = 0.08
_REFIT_MAX_COST = 9.0
# Whole boxes of the track nearest in time that say where its edges are.
_EDGE_REFERENCE_BOXES = 10


def _size_noise(dims: np.ndarray, base: float) -> np.ndarray:
    """Noise of each measured position from how far its box's fitted size is from the track's.

    A box whose fitted size differs from the vehicle's (a piece missing or a
    neighbour joined) has its centre off by part of that: it counts as a
    less certain measurement.
    """
    if len(dims) < 3:
        return np.full(len(dims), float(base))
    dev = np.abs(dims[:, :2] - np.median(dims[:, :2], axis=0)).max(axis=1)
    return np.hypot(base, _SIZE_NOISE_SHARE * dev)


def _reaches_below(tracked: TrackedBoxes) -> np.ndarray:
    """Per box: does its bottom edge reach into the box of another vehicle below it?

    True when another track's box of the same frame starts inside the box's
    lower half and ends below it, the two overlapping across at least half
    the narrower width.
    """
    hit = np.zeros(len(tracked.frame), bool)
    order = np.argsort(tracked.frame, kind="stable")
    starts = np.flatnonzero(np.diff(tracked.frame[order], prepend=-1))
    for rows in np.split(order, starts[1:]):
        if len(rows) < 2:
            continue
        b, tid = tracked.boxes_ref[rows], tracked.track_id[rows]
        # Pairs (box i, other box j) of the frame.
        across = np.minimum(b[:, None, 2], b[None, :, 2]) - np.maximum(b[:, None, 0], b[None, :, 0])
        width = b[:, 2] - b[:, 0]
        wide = across >= 0.5 * np.minimum(width[:, None], width[None, :])
        mid = 0.5 * (b[:, 1] + b[:, 3])
        reach = (b[None, :, 3] > b[:, None, 3]) & (b[None, :, 1] < b[:, None, 3]) & (b[None, :, 1] > mid[:, None])
        hit[rows] = np.any(wide & reach & (tid[:, None] != tid[None, :]), axis=1)
    return hit


def _resolve_edges(
    fits: FootprintFits,
    reaches_below: np.ndarray,
    boxes: np.ndarray | None = None,
    frames: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """One footprint fit per box: the footprint centres (N, 2) and fitted sizes (N, 3).

    Where a box is best explained with one of its edges left out, one box
    alone cannot tell which: without the top or without the bottom edge fit
    about equally well, a vehicle's height apart on the ground, and the
    lower misfit of the two picks at random. Seen obliquely, its bottom
    edge may reach into the box of a vehicle below it in the picture: that
    vehicle is nearer the camera and hides what lies behind it, so the
    strip they share is its roof, joined to the blob of the vehicle behind,
    and the bottom edge is left out. Otherwise the track tells: with
    ``boxes`` and ``frames``, the top and bottom edges of the box are
    compared with where the track's whole boxes (those best explained by
    all four edges) put them at that frame, and an edge that is off by
    more than ``_EDGE_OFF_PX`` and by more than twice the other is left
    out. A box that neither rule settles keeps all four edges (its fit
    lies between the two).
    """
    rows = np.arange(len(fits.best))
    choice = np.zeros(len(rows), np.int64)
    doubtful = fits.best != 0
    choice[doubtful & reaches_below] = FIT_DROPS.index(3)
    if boxes is not None and frames is not None:
        ask = np.flatnonzero(doubtful & ~reaches_below)
        pred = _edges_from_whole_boxes(boxes, frames, ~doubtful, ask)
        top, bottom = np.abs(boxes[ask, 1] - pred[:, 1]), np.abs(boxes[ask, 3] - pred[:, 3])
        known = np.isfinite(pred[:, 1])
        choice[ask[known & (top > _EDGE_OFF_PX) & (top > 2 * bottom)]] = FIT_DROPS.index(1)
        choice[ask[known & (bottom > _EDGE_OFF_PX) & (bottom > 2 * top)]] = FIT_DROPS.index(3)
    return fits.xy[rows, choice], fits.dims[rows, choice]


def _usual_length(lengths: np.ndarray) -> float:
    """The length most of a track's fits agree on: the median of those near the densest place."""
    grid = np.linspace(lengths.min(), lengths.max(), 200)
    near = np.abs(lengths[None, :] - grid[:, None]) <= _SAME_LENGTH_M
    densest = float(grid[int(np.argmax(near.sum(axis=1)))])
    return float(np.median(lengths[np.abs(lengths - densest) <= _SAME_LENGTH_M]))


def _resolve_lengths(
    camera: CameraGeometry,
    boxes_u: np.ndarray,
    boxes_ref: np.ndarray,
    frames: np.ndarray,
    heading: np.ndarray,
    xy: np.ndarray,
    dims: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Refit the boxes of one track that a neighbour's piece makes too long at one end.

    A vehicle driving beside or just ahead of another (seen obliquely, a car
    in the next lane whose roof touches the far vehicle's side in the
    picture) is now and then one blob with it: the box runs past the
    vehicle at one end, and the fit, which always keeps the left and right
    edges, takes it for a longer vehicle and moves its centre by up to half
    the extra length. The vehicle's length is the one most of the track's
    fits agree on (:func:`_usual_length`). A box whose fit is longer by more
    than ``_LONG_BY_M`` (or ``_LONG_BY_SHARE`` of it), and which is at least
    ``_WIDER_BY_PX`` (or ``_WIDER_BY_SHARE``) wider in the picture than the
    track's boxes of the usual length put it at its frame (the line through
    the ten nearest in time, as in :func:`_resolve_edges`), is refitted
    without the side edge that is off by more than ``_EDGE_OFF_PX`` and by
    more than twice the other, with the track's usual size
    (:func:`dtdata.ground.refit_without_edge`); the refit is kept when its
    misfit is at most ``_REFIT_MAX_COST`` (a box wrong in another edge too
    keeps its fit). Only longer boxes are refitted: a track joined with a
    neighbour for most of its life has the joined length as its usual one,
    and its shorter boxes are the right ones.
    """
    n = len(frames)
    if n <= _EDGE_REFERENCE_BOXES:
        return xy, dims
    length = _usual_length(dims[:, 0])
    width, height = (float(v) for v in np.median(dims[:, 1:], axis=0))
    long = dims[:, 0] - length > max(_LONG_BY_M, _LONG_BY_SHARE * length)
    if not long.any() or (~long).sum() < _EDGE_REFERENCE_BOXES:
        return xy, dims
    ask = np.flatnonzero(long)
    pred = _edges_from_whole_boxes(boxes_ref, frames, ~long, ask)
    left, right = np.abs(boxes_ref[ask, 0] - pred[:, 0]), np.abs(boxes_ref[ask, 2] - pred[:, 2])
    expected = pred[:, 2] - pred[:, 0]
    wider = np.abs(boxes_ref[ask, 2] - boxes_ref[ask, 0] - expected) >= np.maximum(_WIDER_BY_PX, _WIDER_BY_SHARE * expected)
    xy, dims = xy.copy(), dims.copy()
    for edge, off, other in ((0, left, right), (2, right, left)):
        rows = ask[wider & (off > _EDGE_OFF_PX) & (off > 2 * other)]
        if len(rows) == 0:
            continue
        usual = np.tile((length, width, height), (len(rows), 1))
        fit_xy, fit_dims, cost = refit_without_edge(camera, boxes_u[rows], heading[rows], usual, xy[rows], edge)
        good = cost <= _REFIT_MAX_COST
        xy[rows[good]], dims[rows[good]] = fit_xy[good], fit_dims[good]
    return xy, dims


def _edges_from_whole_boxes(boxes: np.ndarray, frames: np.ndarray, whole: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """Where a track's whole boxes put the four edges of boxes ``rows`` at their frames (len(rows), 4).

    A straight line through each edge of the ``_EDGE_REFERENCE_BOXES``
    whole boxes nearest in time; NaN when the track has fewer whole boxes.
    """
    k = _EDGE_REFERENCE_BOXES
    out = np.full((len(rows), 4), np.nan)
    if whole.sum() < k:
        return out
    wf, wb = frames[whole].astype(np.float64), boxes[whole]  # frames increase along a track
    for n, f in enumerate(frames[rows]):
        # The k nearest in time lie among the k on either side of the frame.
        at = int(np.searchsorted(wf, f))
        lo = max(0, at - k)
        near = lo + np.argsort(np.abs(wf[lo : at + k] - f), kind="stable")[:k]
        if np.ptp(wf[near]) > 0:
            slope, icpt = np.polyfit(wf[near], wb[near], 1)
            out[n] = slope * f + icpt
        else:
            out[n] = wb[near].mean(axis=0)
    return out


def _settled(mine: np.ndarray, whole: np.ndarray, run: int = _SETTLED_RUN) -> np.ndarray:
    """The whole boxes of one track from its entry to its exit, as a row mask.

    A vehicle entering the view is cut by the border for several frames; a
    detector's box can then miss the border by a few pixels in one frame and
    look whole although half the vehicle is outside. The track's measured
    span therefore starts at the first whole box followed by ``run - 1``
    more whole boxes, and ends at the last one preceded by as many; whole
    boxes between cut ones at either end are left out.
    """
    idx = np.flatnonzero(mine)
    ok = whole[idx]
    if len(idx) == 0 or not ok.any():
        return mine & whole
    streak = np.convolve(ok.astype(int), np.ones(run, int), mode="valid") == run
    if not streak.any():
        return mine & whole
    start = int(np.argmax(streak))
    end = len(ok) - int(np.argmax(streak[::-1])) - 1 + run - 1
    sel = np.zeros_like(mine)
    sel[idx[start : end + 1][ok[start : end + 1]]] = True
    return sel


def _size_on_ground(
    boxes_ref: np.ndarray, cal: Calibration, heading_deg: np.ndarray | None
) -> tuple[float, float]:
    """Median extent of the boxes' ground footprints along and across the heading.

    Without a heading, the direction of travel from the first to the last box is used.
    """
    along, across = _box_sizes(boxes_ref, cal, heading_deg)
    length, width = np.median(along), np.median(across)
    # An axis-aligned box of a diagonal vehicle overstates both; the shorter
    # side is the better width estimate.
    return float(max(length, width)), float(min(length, width))


def _box_sizes(
    boxes_ref: np.ndarray, cal: Calibration, heading_deg: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray]:
    """Per box: extent of its ground footprint along and across the heading (m)."""
    b = boxes_ref
    corners = np.stack([b[:, [0, 1]], b[:, [2, 1]], b[:, [2, 3]], b[:, [0, 3]]], axis=1)
    g = cal.to_ground(corners.reshape(-1, 2)).reshape(-1, 4, 2)
    if heading_deg is None:
        c = g.mean(axis=1)
        d = c[-1] - c[0]
        heading_deg = np.full(len(b), np.degrees(np.arctan2(d[1], d[0])) if np.hypot(*d) > 0 else 0.0)
    h = np.radians(heading_deg)
    d = np.stack([np.cos(h), np.sin(h)], 1)[:, None, :]
    nrm = np.stack([-np.sin(h), np.cos(h)], 1)[:, None, :]
    along = (g * d).sum(-1)
    across = (g * nrm).sum(-1)
    return along.max(1) - along.min(1), across.max(1) - across.min(1)


def _track_suspicions(
    ground: np.ndarray, kin_xy: np.ndarray, along: np.ndarray, across: np.ndarray, cls: str
) -> tuple[bool, bool]:
    """(suspected identity switch, unstable class) of one track.

    An identity switch shows as a measured position far from the smoothed
    path (over ``_ID_SWITCH_RESIDUAL_M``) or as a sudden lasting change of
    footprint length (median of the first and second half differ by over
    40 %). The class is unstable when the class of the running 1-s median
    size differs from the track's class on over 30 % of its detections.
    """
    resid = np.hypot(*(ground - kin_xy).T)
    half = len(along) // 2
    jump = False
    if half >= 5:
        a, b = np.median(along[:half]), np.median(along[half:])
        jump = bool(max(a, b) > 1.4 * min(a, b))
    switch = bool(resid.max(initial=0.0) > _ID_SWITCH_RESIDUAL_M) or jump
    if cls == "unknown" or len(along) < 15:
        return switch, False
    s_along = pd.Series(np.maximum(along, across)).rolling(15, center=True, min_periods=5).median()
    s_across = pd.Series(np.minimum(along, across)).rolling(15, center=True, min_periods=5).median()
    per = np.array([classify_size(a, b) for a, b in zip(s_along, s_across, strict=True)])
    return switch, bool(np.mean(per != cls) > 0.3)


def _interactions(
    flight: Flight,
    cal: Calibration,
    inputs: list[TrackInput],
    tracks: pd.DataFrame,
    meta: pd.DataFrame,
    fps: float,
    picture: PictureSampler | None = None,
) -> tuple[pd.DataFrame, pd.DataFrame, LaneMap]:
    """Lanes, neighbours, headways and overlaps; their per-track summaries in tracksMeta."""
    xy = tracks[["xCenter", "yCenter"]].to_numpy(np.float64)
    vxy = tracks[["xVelocity", "yVelocity"]].to_numpy(np.float64)
    lane_map = lane_map_for(flight.lanes, cal.to_ground, xy, vxy, f"{flight.field_path}.lanes", picture)
    for w in lane_map.warnings:
        log.warning("%s: %s", flight.id, w)
    lengths = {t.track_id: t.length for t in inputs}
    widths = {t.track_id: t.width for t in inputs}
    spec = flight.lanes
    margin = spec.hysteresis_m if spec else HYSTERESIS_MARGIN_M
    seconds = spec.hysteresis_s if spec else HYSTERESIS_SECONDS
    tracks, changes = annotate(tracks, lane_map, lengths, fps, margin, seconds)
    overlap = overlapping_tracks(tracks, lengths, widths)
    meta = meta.copy()
    if lane_map.lanes:
        meta["numLaneChanges"] = pd.array([changes.get(int(t)) for t in meta["trackId"]], dtype="Int32")
    g = tracks.groupby("trackId")
    for col, src in (("minDHW", "dhw"), ("minTHW", "thw"), ("minTTC", "ttc")):
        meta[col] = meta["trackId"].map(g[src].min())
    meta["flagOverlap"] = meta["trackId"].isin(overlap)
    return tracks, meta, lane_map


def _lanes_manifest(lane_map: LaneMap) -> dict[str, Any]:
    return {
        "source": lane_map.source,
        "warnings": list(lane_map.warnings),
        "lanes": [
            {"id": ln.id, "width": ln.width, "centerline": np.round(ln.centerline, 3).tolist()}
            for ln in lane_map.lanes
        ],
    }


def _recording_meta(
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
            "medianPositionStd": _median_or_none(tracks["positionStd"].tolist()) if len(tracks) else None,
            "numDegradedFrames": int(sum(not t.ok for t in transforms)),
            "videoStart": first / info.fps,
            "dtdataVersion": __version__,
        }
    )
    return pd.DataFrame([row])


def _median_or_none(values: list[float]) -> float | None:
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    return float(np.median(v)) if len(v) else None


def _manifest(
    recipe: Recipe,
    flight: Flight,
    video: Path,
    truth: Path | None,
    info: VideoInfo,
    cal: Calibration,
    transforms: list[FrameTransform],
    timings: dict[str, float],
    cache_dir: Path | None = None,
) -> dict[str, Any]:
    import av
    import filterpy
    import pyarrow

    settings = flight.settings.to_dict()
    degraded = [t.frame for t in transforms if not t.ok]
    errors = [t.error_px for t in transforms if t.ok and t.inliers > 0]
    return {
        "dtdataVersion": __version__,
        "created": datetime.now(UTC).isoformat(timespec="seconds"),
        "recordingId": flight.id,
        "dataset": recipe.name,
        "recipe": {"path": str(recipe.path) if recipe.path else None, "sha256": recipe.sha256},
        "settings": settings,
        "settingsSha256": hashlib.sha256(json.dumps(settings, sort_keys=True).encode()).hexdigest(),
        "synthetic": flight.synthetic.to_dict() if flight.synthetic else None,
        "inputs": {
            "video": {"path": str(video.resolve()), "sha256": file_sha256(video, cache_dir), "bytes": video.stat().st_size},
            "truth": None if truth is None else {"path": str(truth.resolve()), "sha256": file_sha256(truth, cache_dir)},
        },
        "video": {"width": info.width, "height": info.height, "fps": info.fps, "frames": info.num_frames},
        "schemaVersions": {t: schema.schema_version(t) for t in schema.TABLES + schema.EXTRA_TABLES},
        "calibration": {
            "numGcps": int(len(cal.pixels)),
            "rmseM": cal.rmse_m,
            "residualsM": [round(float(r), 6) for r in cal.residuals_m],
            "homography": cal.H.tolist(),
            "gcps": [
                {"pixel": [float(u), float(v)], "world": [float(x), float(y)], "residualM": round(float(r), 6)}
                for (u, v), (x, y), r in zip(cal.pixels, cal.world, cal.residuals_m, strict=True)
            ],
        },
        "registration": {
            "frames": len(transforms),
            "degradedFrames": degraded[:1000],
            "numDegraded": len(degraded),
            "medianErrorPx": float(np.median(errors)) if errors else None,
            "medianCoverage": _median_or_none([t.coverage for t in transforms if t.ok]),
            "keyframes": sorted({t.anchor for t in transforms if t.ok and t.anchor != flight.reference_frame and t.anchor >= 0}),
        },
        "timings": timings,
        "environment": {
            "python": platform.python_version(),
            "platform": platform.platform(),
            "numpy": np.__version__,
            "pandas": pd.__version__,
            "pyarrow": pyarrow.__version__,
            "opencv": cv2.__version__,
            "av": av.__version__,
            "filterpy": getattr(filterpy, "__version__", "unknown"),
        },
    }

