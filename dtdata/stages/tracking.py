"""Stage runner: registration, detection and tracking of one flight (or its imported tracks)."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from dtdata.building.executor import file_sha256
from dtdata.building.output import BuildFolder
from dtdata.errors import InputError
from dtdata.geometry.calibrate import (
    Calibration,
)
from dtdata.recipe import Flight
from dtdata.resources import code_version
from dtdata.stages.common import PREFETCH, Progress, Timer
from dtdata.stages.detection import (
    ScaledDetector,
    cached_detections,
    detect_frames,
    detection_cache,
    detection_scale,
    make_detector,
)
from dtdata.stages.frames import (
    background_image,
    background_samples,
    check_registration,
    make_registrar,
    reference_image,
    register_frames,
    registration_size,
)
from dtdata.track import MultiTracker
from dtdata.types import Detections, FrameTransform, TrackedBoxes
from dtdata.video.decode import (
    VideoInfo,
    View,
    iter_frame_views,
    prefetch,
)
from dtdata.video.stabilize import identity_transform
from dtdata.video.warp import (
    box_to_frame,
    scale_matrix,
    scaled_size,
    valid_mask_scaled,
    warp_scaled,
)

log = logging.getLogger(__name__)


def tracking_key(flight: Flight, video: Path, folder: BuildFolder) -> str:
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


def track_flight(
    flight: Flight,
    video: Path,
    info: VideoInfo,
    first: int,
    stop: int,
    roi_mask: np.ndarray | None,
    cal: Calibration,
    progress: Progress,
    timer: Timer,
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
        transforms, samples, valid = register_frames(flight, video, info, first, stop, progress, cal)
    timer.add("register", t0)
    if not transforms:
        raise InputError(f"{video}: no frames between start and end of {flight.field_path}")
    t0 = time.perf_counter()
    if imported is not None:
        tracked = imported_tracks(imported, transforms, first, flight.tracks.space)
    else:
        background = background_image(flight, samples, valid)
        del samples, valid
        if background is not None:
            timer.add("background", t0)
        t0 = time.perf_counter()
        tracked = detect_and_track(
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
    timer: Timer,
    folder: BuildFolder,
    scale: float,
) -> tuple[list[FrameTransform], TrackedBoxes]:
    """:func:`track_flight` for the built-in detector at a processing ``scale`` below 1.

    The background comes from a sparse first pass
    (:func:`background_samples`); then one pass decodes every frame,
    scaled while decoding, and registers, detects and tracks it. Detections
    in the detection cache are reused (the pass then only registers). The
    ``register`` and ``detect+track`` timings are the time spent in each
    (they overlap in wall time, and decoding is in neither).
    """
    t0 = time.perf_counter()
    size = (info.width, info.height)
    det_size = scaled_size(info, scale)
    st = flight.settings.stabilization
    reg_size = registration_size(flight, info)
    ref = reference_image(flight, video, reg_size) if st.enabled else None
    samples, valid = background_samples(flight, video, info, first, stop, det_size, ref)
    background = background_image(flight, samples, valid)
    del samples, valid
    timer.add("background", t0)
    registrar = None if ref is None else make_registrar(flight, info, ref, reduced=True)
    cache, key, settings = detection_cache(flight, video, first, stop, folder.cache)
    hit = cache.load(key) if cache is not None else None
    if hit is not None and len(hit) != stop - first:
        hit = None
    detector = None if hit is not None else ScaledDetector(flight, info, background, roi_mask, cal)
    views = [View(*reg_size, "gray")] if registrar is not None else []
    if detector is not None:
        views.append(View(*det_size, "bgr24"))
    S = scale_matrix(det_size, size)
    transforms: list[FrameTransform] = []
    done: list[Detections] = []
    spent = {"register": 0.0, "detect+track": 0.0}

    def registered() -> Iterator[tuple[int, FrameTransform, np.ndarray | None]]:
        frames = prefetch(iter_frame_views(video, views, first, stop), PREFETCH) if views else (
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
        for k, (i, tr, img) in enumerate(prefetch(registered(), PREFETCH)):
            transforms.append(tr)
            t = time.perf_counter()
            if detector is not None:
                dets = detector.detect(warp_scaled(img, tr, S, det_size), i, valid_mask_scaled(tr, S, det_size))
                done.append(dets)
            else:
                dets = hit[k]
            yield dets, None
            spent["detect+track"] += time.perf_counter() - t

    tracked = track_detections(flight, detections(), transforms, first, stop - first, progress, cal)
    if not transforms:
        raise InputError(f"{video}: no frames between start and end of {flight.field_path}")
    check_registration(flight, video, transforms)
    if cache is not None and detector is not None:
        cache.store(key, done, settings)
    for stage, t in spent.items():
        timer.timings[stage] = round(timer.timings.get(stage, 0.0) + t, 4)
    return transforms, tracked


def detect_and_track(
    flight: Flight,
    video: Path,
    info: VideoInfo,
    transforms: list[FrameTransform],
    background: np.ndarray | None,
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
        detector = make_detector(flight, info, background, roi_mask, cal)
        pairs: Iterator[tuple[Detections, np.ndarray | None]] = (
            (dets, ref) for _, dets, ref in detect_frames(detector, video, info, transforms, first)
        )
    else:
        pairs = (
            (dets, None)
            for _, dets in cached_detections(flight, video, info, transforms, background, roi_mask, first, cal, cache_dir)
        )
    return track_detections(flight, pairs, transforms, first, len(transforms), progress, cal)


def track_detections(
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
    tracker = flight_tracker(flight, cal.to_ground if cal is not None else None)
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
        boxes_frame[k] = box_to_frame(box, transforms[f - first].H)
    order = np.lexsort((frames, ids))
    return TrackedBoxes(
        frames[order], ids[order], boxes_ref[order], boxes_frame[order], np.array([r[3] for r in rows])[order]
    )


def flight_tracker(flight: Flight, to_ground: Callable[[np.ndarray], np.ndarray] | None) -> MultiTracker:
    """A fresh tracker (ids from 1) for this flight, from its recipe settings."""
    from dtdata.track import make_tracker

    tr = flight.settings.tracker
    return make_tracker(tr.name, tr.params(), to_ground=to_ground)


def read_tracks(flight: Flight) -> Any:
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


def tracks_info(flight: Flight, rows: Any) -> VideoInfo:
    """A stand-in for the video of a flight of imported tracks: size and rate from the recipe."""
    assert flight.frame_size is not None and flight.fps is not None and flight.tracks is not None
    n = int(rows.frame.max()) + 1 if len(rows) else 0
    w, h = flight.frame_size
    return VideoInfo(path=flight.tracks.path, width=w, height=h, fps=flight.fps, num_frames=n, codec="none")


def imported_tracks(rows: Any, transforms: list[FrameTransform], first: int, space: str) -> TrackedBoxes:
    """Imported track rows inside the frame range, in reference and frame pixels."""
    stop = first + len(transforms)
    sel = (rows.frame >= first) & (rows.frame < stop)
    frames, ids, boxes = rows.frame[sel], rows.track_id[sel], rows.boxes[sel]
    other = np.empty_like(boxes)
    for k, (f, b) in enumerate(zip(frames, boxes, strict=True)):
        H = transforms[f - first].H
        # frame -> reference uses H, reference -> frame its inverse (as box_to_frame does).
        other[k] = box_to_frame(b, np.linalg.inv(H)) if space == "frame" else box_to_frame(b, H)
    boxes_ref, boxes_frame = (other, boxes) if space == "frame" else (boxes, other)
    order = np.lexsort((frames, ids))
    return TrackedBoxes(frames[order], ids[order], boxes_ref[order], boxes_frame[order], rows.scores[sel][order])
