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

from dtdata import __version__, registry, schema
from dtdata.calibrate import CLASS_HEIGHT_M, Calibration, box_anchor, fit_homography, parallax_scale
from dtdata.detect.motion import MotionDetector, median_background, modal_background
from dtdata.errors import CalibrationError, InputError, RecipeError, SchemaError
from dtdata.kinematics import smooth_track
from dtdata.output import BuildFolder, write_json_atomic
from dtdata.recipe import Flight, Recipe, load_recipe
from dtdata.stabilize import Registrar, identity_transform
from dtdata.tables import TrackInput, classify_size, tracks_meta_table, tracks_table
from dtdata.types import Detections, FrameTransform, TrackedBoxes
from dtdata.validation import validate_recording
from dtdata.video import VideoInfo, iter_frames, probe

__all__ = ["build", "BuildResult", "RecordingResult", "Progress"]

log = logging.getLogger(__name__)

#: ``progress(flight id, stage, done, total)``; total is 0 when unknown.
Progress = Callable[[str, str, int, int], None]

# Boxes within this many pixels of the frame edge count as cut by it.
_BORDER_MARGIN_PX = 8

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
) -> BuildResult:
    """Build every flight of a recipe into per-recording Parquet tables.

    Args:
        recipe: A loaded recipe or the path of a recipe file.
        out: Output folder; overrides the recipe's ``dataset.output``.
        progress: Optional callback ``(flight id, stage, done, total)``.

    Returns:
        Where the recordings were written, with counts and timings.

    Raises:
        RecipeError, UsageError: The recipe or the output folder is unusable.
        InputError, CalibrationError, SchemaError: A flight's data failed.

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
    results = [_build_flight(recipe, f, folder, progress) for f in recipe.flights]
    return BuildResult(output=folder.path, recordings=tuple(results))


# -- one flight -------------------------------------------------------------------


@dataclass
class _Timer:
    timings: dict[str, float] = field(default_factory=dict)

    def add(self, stage: str, t0: float) -> None:
        self.timings[stage] = round(self.timings.get(stage, 0.0) + time.perf_counter() - t0, 4)


def _build_flight(recipe: Recipe, flight: Flight, folder: BuildFolder, progress: Progress) -> RecordingResult:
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
    try:
        cal = fit_homography([g.pixel for g in flight.gcps], [g.world for g in flight.gcps])
    except CalibrationError as exc:
        raise CalibrationError(f"{flight.field_path}.{exc}") from None
    roi_mask = _roi_mask(flight, info)

    t0 = time.perf_counter()
    if flight.video is None and flight.synthetic is None:
        transforms = [identity_transform(i) for i in range(first, stop)]
    else:
        transforms, samples = _register(flight, video, info, first, stop, progress)
    timer.add("register", t0)
    if not transforms:
        raise InputError(f"{video}: no frames between start and end of {flight.field_path}")
    t0 = time.perf_counter()
    if imported is not None:
        tracked = _imported_tracks(imported, transforms, first, flight.tracks.space)
    else:
        background = (
            median_background(samples) if flight.settings.detector.background == "median" else modal_background(samples)
        )
        del samples
        timer.add("background", t0)
        t0 = time.perf_counter()
        tracked = _detect_and_track(
            flight, video, info, transforms, background, roi_mask, first, stop, progress, cal, folder.cache
        )
    timer.add("detect+track", t0)

    t0 = time.perf_counter()
    inputs = _kinematics(flight, tracked, cal, info, first, transforms)
    timer.add("kinematics", t0)

    t0 = time.perf_counter()
    num_frames = len(transforms)
    tracks = tracks_table(inputs, info.fps)
    meta = tracks_meta_table(inputs, info.fps)
    rec = _recording_meta(recipe, flight, info, cal, meta, tracks, transforms, first)
    with folder.stage(flight.id) as staging:
        for name, df in (("tracks", tracks), ("tracksMeta", meta), ("recordingMeta", rec)):
            pq.write_table(schema.to_arrow(name, df), staging / f"{name}.parquet")
        report = validate_recording(staging)
        if not report.ok:
            raise SchemaError(f"{flight.field_path}: built tables break their schema:\n{report.to_text(limit=10)}")
        timer.add("write", t0)
        manifest = _manifest(recipe, flight, video, truth, info, cal, transforms, timer.timings)
        write_json_atomic(staging / "manifest.json", manifest)
    log.info("%s: %d tracks over %d frames", flight.id, len(meta), num_frames)
    return RecordingResult(flight.id, folder.path / flight.id, len(meta), num_frames, timer.timings)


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


def _register(
    flight: Flight, video: Path, info: VideoInfo, first: int, stop: int, progress: Progress
) -> tuple[list[FrameTransform], list[np.ndarray]]:
    """Pass 1: frame-to-reference transforms and background samples (in reference pixels)."""
    st = flight.settings.stabilization
    total = stop - first
    n_samples = min(flight.settings.detector.background_frames, max(total, 1))
    wanted = set(np.linspace(first, first + max(total, 1) - 1, n_samples).round().astype(int).tolist())
    registrar = None
    if st.enabled:
        ref = next(iter_frames(video, flight.reference_frame, flight.reference_frame + 1), None)
        if ref is None:
            raise InputError(f"{video}: cannot decode reference frame {flight.reference_frame}")
        registrar = Registrar(ref[1], st.max_width_px, st.max_features, st.ransac_px)
    transforms: list[FrameTransform] = []
    samples: list[np.ndarray] = []
    size = (info.width, info.height)
    for i, img in iter_frames(video, first, stop):
        t = registrar.register(img, i) if registrar else identity_transform(i)
        transforms.append(t)
        if i in wanted:
            samples.append(_warp(img, t, size))
        if len(transforms) % 25 == 0:
            progress(flight.id, "register", len(transforms), total)
    progress(flight.id, "register", len(transforms), total)
    return transforms, samples


def _warp(img: np.ndarray, t: FrameTransform, size: tuple[int, int]) -> np.ndarray:
    if np.allclose(t.H, np.eye(3)):
        return img
    return cv2.warpPerspective(img, t.H, size, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


def _valid_mask(t: FrameTransform, size: tuple[int, int]) -> np.ndarray | None:
    if np.allclose(t.H, np.eye(3)):
        return None
    ones = np.full((size[1], size[0]), 255, np.uint8)
    m = cv2.warpPerspective(ones, t.H, size, flags=cv2.INTER_NEAREST, borderValue=0)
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
    return MotionDetector(
        background,
        d.threshold,
        d.min_area_px,
        d.max_area_fraction,
        d.morph_kernel_px,
        roi_mask,
        to_ground=None if cal is None else cal.to_ground,
        min_area_m2=d.min_area_m2,
        max_vehicle_width_m=d.max_vehicle_width_m,
        max_car_length_m=d.max_car_length_m,
        update_seconds=d.update_seconds,
        fps=info.fps,
        shadow_ratio=(d.shadow_low, d.shadow_high) if d.shadow_suppression else None,
        hold_frames=int(round(d.hold_seconds * info.fps)),
        low_threshold=d.low_threshold,
        colour_cut=flight.view == "top-down",
    )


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
    size = (info.width, info.height)
    if flight.settings.detector.name == "file":
        # Imported boxes: no decoding; frame boxes are mapped into the reference frame.
        for k, t in enumerate(transforms):
            dets = detector.detect(None, first + k)
            yield first + k, _dets_to_reference(dets, t)
        return
    for i, img in iter_frames(video, first, first + len(transforms)):
        t = transforms[i - first]
        yield i, detector.detect(_warp(img, t, size), i, _valid_mask(t, size))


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
    if cache_dir is None or not flight.settings.detector.cache or flight.settings.detector.name == "file":
        yield from iter_detections(flight, video, info, transforms, background, roi_mask, first, cal)
        return
    from dtdata.detect.cache import DetectionCache, cache_key, video_hash

    settings = {
        "detector": dataclasses.asdict(flight.settings.detector),
        "stabilization": dataclasses.asdict(flight.settings.stabilization),
        "frames": [first, first + len(transforms)],
        "reference_frame": flight.reference_frame,
        "roi": flight.roi,
        "gcps": [(g.pixel, g.world) for g in flight.gcps],
    }
    d = flight.settings.detector
    if d.name == "onnx" and d.model:
        settings["model_sha256"] = video_hash(d.model) if Path(d.model).is_file() else None
    cache = DetectionCache(cache_dir, flight.id)
    key = cache_key(video_hash(video), settings)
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
    map boxes back to frame pixels."""
    tr = flight.settings.tracker
    tracker = registry.resolve("tracker", tr.name)(tr.iou_threshold, tr.max_age, tr.min_hits)
    rows: list[tuple[int, int, np.ndarray, float]] = []
    total = len(transforms)
    dets_iter = _cached_detections(flight, video, info, transforms, background, roi_mask, first, cal, cache_dir)
    for n, (_, dets) in enumerate(dets_iter):
        rows.extend(tracker.update(dets))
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


def _box_to_frame(box: np.ndarray, H: np.ndarray) -> np.ndarray:
    corners = np.array([[box[0], box[1]], [box[2], box[1]], [box[2], box[3]], [box[0], box[3]]])
    p = cv2.perspectiveTransform(corners.reshape(-1, 1, 2), np.linalg.inv(H)).reshape(-1, 2)
    return np.array([p[:, 0].min(), p[:, 1].min(), p[:, 0].max(), p[:, 1].max()])


def _cut_by_border(boxes_frame: np.ndarray, info: VideoInfo) -> np.ndarray:
    """True for boxes that touch the frame border: the vehicle is only partly in view."""
    b = boxes_frame
    m = _BORDER_MARGIN_PX
    return (b[:, 0] <= m) | (b[:, 1] <= m) | (b[:, 2] >= info.width - m) | (b[:, 3] >= info.height - m)


def _kinematics(
    flight: Flight,
    tracked: TrackedBoxes,
    cal: Calibration,
    info: VideoInfo,
    first: int,
    transforms: list[FrameTransform],
) -> list[TrackInput]:
    """Per track: ground anchor -> smoothed kinematics, size estimate, final id.

    Boxes cut by the frame border do not measure where the vehicle is (the
    visible part moves at a different speed), so they are left out; a track
    spans its first to its last whole box.
    """
    fps = info.fps
    sm, tr = flight.settings.smoothing, flight.settings.tracker
    cut = _cut_by_border(tracked.boxes_frame, info)
    whole = ~cut
    degraded_frames = np.array([not t.ok for t in transforms])
    H_inv = np.linalg.inv(cal.H)
    nadir = np.array([(info.width - 1) / 2.0, (info.height - 1) / 2.0])
    out: list[TrackInput] = []
    ids = np.unique(tracked.track_id)
    # Final ids follow the order in which tracks first appear.
    by_first = sorted(ids, key=lambda i: (tracked.frame[tracked.track_id == i].min(), i))
    next_id = 1
    for tid in by_first:
        sel = (tracked.track_id == tid) & whole
        if sel.sum() < tr.min_track_frames:
            continue
        frames = tracked.frame[sel] - first
        boxes_ref = tracked.boxes_ref[sel]
        anchors = box_anchor(boxes_ref, flight.settings.anchor, flight.view)
        if flight.view == "top-down":
            # Roofs sit farther from the nadir than footprints: undo the parallax
            # with the height typical of the vehicle's class.
            length, width = _size_on_ground(boxes_ref, cal, None)
            k = parallax_scale(CLASS_HEIGHT_M[classify_size(length, width)], flight.altitude)
            anchors = nadir + (anchors - nadir) * k
            boxes_ref = np.concatenate([nadir + (boxes_ref[:, :2] - nadir) * k, nadir + (boxes_ref[:, 2:] - nadir) * k], 1)
        ground = cal.to_ground(anchors)
        kin = smooth_track(frames, ground, fps, sm.method, sm.position_noise_m, sm.jerk_std, sm.window)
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
        anchor_ref = cv2.perspectiveTransform(np.stack([kin.x, kin.y], 1).reshape(-1, 1, 2), H_inv).reshape(-1, 2)
        length, width = _size_on_ground(boxes_ref, cal, kin.heading[pos])
        degraded = degraded_frames[kin.frames]
        out.append(TrackInput(next_id, kin, boxes, anchor_ref, length, width, at_border, degraded))
        next_id += 1
    return out


def _size_on_ground(
    boxes_ref: np.ndarray, cal: Calibration, heading_deg: np.ndarray | None
) -> tuple[float, float]:
    """Median extent of the boxes' ground footprints along and across the heading.

    Without a heading, the direction of travel from the first to the last box is used.
    """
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
    length = np.median(along.max(1) - along.min(1))
    width = np.median(across.max(1) - across.min(1))
    # An axis-aligned box of a diagonal vehicle overstates both; the shorter
    # side is the better width estimate.
    return float(max(length, width)), float(min(length, width))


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
            "latOrigin": None,
            "lonOrigin": None,
            "numLanes": None,
            "medianPositionStd": None,
            "numDegradedFrames": int(sum(not t.ok for t in transforms)),
            "videoStart": first / info.fps,
            "dtdataVersion": __version__,
        }
    )
    return pd.DataFrame([row])


def _sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _manifest(
    recipe: Recipe,
    flight: Flight,
    video: Path,
    truth: Path | None,
    info: VideoInfo,
    cal: Calibration,
    transforms: list[FrameTransform],
    timings: dict[str, float],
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
            "video": {"path": str(video), "sha256": _sha256_file(video), "bytes": video.stat().st_size},
            "truth": None if truth is None else {"path": str(truth), "sha256": _sha256_file(truth)},
        },
        "video": {"width": info.width, "height": info.height, "fps": info.fps, "frames": info.num_frames},
        "schemaVersions": {t: schema.schema_version(t) for t in schema.TABLES},
        "calibration": {
            "numGcps": int(len(cal.pixels)),
            "rmseM": cal.rmse_m,
            "residualsM": [round(float(r), 6) for r in cal.residuals_m],
            "homography": cal.H.tolist(),
        },
        "registration": {
            "frames": len(transforms),
            "degradedFrames": degraded[:1000],
            "numDegraded": len(degraded),
            "medianErrorPx": float(np.median(errors)) if errors else None,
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

