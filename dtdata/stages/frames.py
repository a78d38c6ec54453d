"""Stage runner: a flight's frames registered to its reference frame, and its background."""

from __future__ import annotations

import logging
import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from dtdata.errors import InputError
from dtdata.geometry.calibrate import (
    Calibration,
)
from dtdata.recipe import Flight
from dtdata.stages.common import PREFETCH, Progress
from dtdata.stages.detection import detection_scale
from dtdata.types import FrameTransform
from dtdata.video.background import median_background, modal_background
from dtdata.video.decode import (
    SKIP_LEVELS,
    VideoInfo,
    View,
    iter_frame_views,
    iter_frames,
    iter_sparse_frames,
    prefetch,
    to_view,
    truncated_message,
)
from dtdata.video.stabilize import Registrar, RegistrationLimits, identity_transform
from dtdata.video.warp import (
    scale_matrix,
    scaled_size,
    valid_mask,
    valid_mask_scaled,
    warp,
    warp_scaled,
)

log = logging.getLogger(__name__)


def registration_size(flight: Flight, info: VideoInfo) -> tuple[int, int]:
    """Size of the grey pictures that registration works on (``stabilization.max_width_px`` wide at most)."""
    return scaled_size(info, min(1.0, flight.settings.stabilization.max_width_px / float(info.width)))


def make_registrar(flight: Flight, info: VideoInfo, reference: np.ndarray, reduced: bool = False) -> Registrar:
    """The flight's registrar, from its reference frame: full-resolution BGR, or
    (``reduced``) grey at :func:`registration_size`, as the frames it will be given."""
    st = flight.settings.stabilization
    mask = region_mask(flight, info) if st.features_in_roi else None
    limits = RegistrationLimits(st.min_inliers, st.max_error_px, st.min_coverage)
    return Registrar(
        reference, st.max_width_px, st.max_features, st.ransac_px, mask=mask, limits=limits,
        reference_index=flight.reference_frame, label=f"{flight.field_path} ({flight.id})",
        full_size=(info.width, info.height) if reduced else None,
    )


def background_samples(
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
    skipped, see :func:`dtdata.video.decode.iter_sparse_frames`): for each evenly
    spaced wanted frame, the first such frame at or after it. Where they are
    too sparse for ``background_frames`` distinct samples (a short clip),
    a denser level is decoded. The samples are registered to the
    reference in order with their own registrar (at the registration's
    resolution, from ``reference``, the grey reference frame at
    :func:`registration_size`, decoded here when not given); a sample whose
    registration fails is left out.
    """
    st = flight.settings.stabilization
    total = stop - first
    n = min(flight.settings.detector.background_frames, max(total, 1))
    wanted = np.linspace(first, first + max(total, 1) - 1, n).round().astype(int)
    reg_size = registration_size(flight, info)
    if st.enabled and reference is None:
        reference = reference_image(flight, video, reg_size)
    S = scale_matrix(det_size, (info.width, info.height))
    colour, grey = View(*det_size, "bgr24"), View(*reg_size, "gray")
    samples: list[np.ndarray] = []
    valid: list[np.ndarray | None] = []
    # A level that keeps every 4th (BIDIR) or 2nd (NONREF) frame of typical
    # H.264 is tried only where that leaves enough frames, with a margin.
    levels = [lv for lv, every in zip(SKIP_LEVELS, (4, 2, 1), strict=True) if every == 1 or total / every >= 1.25 * n]
    for skip in levels:
        registrar = make_registrar(flight, info, reference, reduced=True) if st.enabled else None
        samples, valid, picked, k = [], [], 0, 0
        for i, frame in iter_sparse_frames(video, first, stop, skip):
            if k >= n or i < wanted[k]:
                continue
            picked += 1
            while k < n and wanted[k] <= i:
                k += 1
            t = registrar.register(to_view(frame, grey), i) if registrar is not None else identity_transform(i)
            if t.ok:
                samples.append(warp_scaled(to_view(frame, colour), t, S, det_size))
                valid.append(valid_mask_scaled(t, S, det_size))
        if picked >= n:
            break
    if not samples:
        raise InputError(
            f"{video}: none of the frames sampled for the background of {flight.field_path} "
            f"({flight.id}) could be registered to reference frame {flight.reference_frame}"
        )
    return samples, valid


def needs_background(flight: Flight) -> bool:
    """Whether the flight's detector works against a background (only the motion detector does)."""
    return flight.settings.detector.name == "motion"


def background_image(
    flight: Flight, samples: list[np.ndarray], valid: list[np.ndarray | None]
) -> np.ndarray | None:
    """The flight's background (``detector.background``: modal or median) from its samples and their masks;
    None where its detector needs none (:func:`needs_background`)."""
    if not needs_background(flight):
        return None
    if flight.settings.detector.background == "median":
        return median_background(samples, valid)
    return modal_background(samples, valid=valid)


def register_frames(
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
    samples come from :func:`background_samples`, as in the build.
    """
    st = flight.settings.stabilization
    total = stop - first
    n_samples = min(flight.settings.detector.background_frames, max(total, 1)) if needs_background(flight) else 0
    wanted = set(np.linspace(first, first + max(total, 1) - 1, n_samples).round().astype(int).tolist())
    size = (info.width, info.height)
    scale = detection_scale(flight, info, cal)
    reduced = scale < 1.0
    transforms: list[FrameTransform] = []
    samples: list[np.ndarray] = []
    valid: list[np.ndarray | None] = []
    frames: Iterator[tuple[int, Any]]
    if reduced:
        reg_size = registration_size(flight, info)
        ref = reference_image(flight, video, reg_size) if st.enabled else None
        registrar = None if ref is None else make_registrar(flight, info, ref, reduced=True)
        # The background samples exactly as the build takes them (a sparse pass).
        samples, valid = background_samples(flight, video, info, first, stop, scaled_size(info, scale), ref)
        views = [View(*reg_size, "gray")] if registrar is not None else []
        frames = ((i, v[0] if v else None) for i, v in prefetch(iter_frame_views(video, views, first, stop), PREFETCH))
    else:
        registrar = make_registrar(flight, info, reference_image(flight, video)) if st.enabled else None
        frames = prefetch(iter_frames(video, first, stop), PREFETCH)
    for i, img in frames:
        t = registrar.register(img, i) if registrar else identity_transform(i)
        transforms.append(t)
        if not reduced and i in wanted:
            samples.append(warp(img, t, size))
            valid.append(valid_mask(t, size))
        if len(transforms) % 25 == 0:
            progress(flight.id, "register", len(transforms), total)
    progress(flight.id, "register", len(transforms), total)
    check_registration(flight, video, transforms)
    return transforms, samples, valid


def check_registration(flight: Flight, video: Path, transforms: list[FrameTransform]) -> None:
    """Stop when most frames could not be registered, or the flight is mostly not
    hovering: the tables would be mostly wrong. Warn about the frames flagged.

    A frame that the registrar flagged because the drone is not hovering (the
    reference has mostly left the view, or one plane no longer explains the
    motion) keeps its own transform and anchor (``anchor >= 0``); a frame whose
    registration failed has ``anchor == -1``.
    """
    from dtdata.video.decode import probe
    from dtdata.video.stabilize import MIN_VIEW_SHARE, view_share

    bad = [t.frame for t in transforms if not t.ok]
    limit = flight.settings.stabilization.max_degraded_fraction
    travel = next((t for t in transforms if not t.ok and t.anchor >= 0), None)
    if travel is not None:
        info = probe(video)
        mask = region_mask(flight, info) if flight.settings.stabilization.features_in_roi else None
        share = view_share(travel.H, (info.width, info.height), mask)
        what = "of the region of interest in reference frame" if mask is not None else "of the reference frame"
        if share < MIN_VIEW_SHARE:
            why = (
                f"from frame {travel.frame} on, only {share:.0%} {what} {flight.reference_frame} is still "
                f"in view (a hovering drone keeps at least {MIN_VIEW_SHARE:.0%})"
            )
        else:
            why = (
                f"from frame {travel.frame} on, one ground plane no longer explains the motion "
                f"(parallax of a travelling camera; {share:.0%} {what} {flight.reference_frame} in view)"
            )
        flagged = sum(1 for t in transforms if not t.ok and t.anchor >= 0)
        if transforms and len(bad) > limit * len(transforms):
            raise InputError(
                f"{flight.field_path} ({flight.id}): {video} is not a hovering flight: {why}; "
                f"{len(bad)} of {len(transforms)} frames are flagged, expected at most {limit:.0%}. "
                f"Build the hovering part with {flight.field_path}.end: {travel.frame / info.fps:.2f} (s)"
            )
        log.warning(
            "%s: %s: the drone is not hovering; %d of %d frames are flagged (registrationDegraded)",
            flight.id, why, flagged, len(transforms),
        )
        bad = [t.frame for t in transforms if not t.ok and t.anchor < 0]
        if not bad:
            return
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


def frame_range(flight: Flight, info: VideoInfo) -> tuple[int, int]:
    """Frames ``first <= i < stop`` of the video that the flight's ``start`` and ``end`` select.

    Raises:
        InputError: ``start`` is past the end, or the window reaches past the
            frames a truncated video holds (:attr:`VideoInfo.readable_frames`).
    """
    n = info.num_frames or 10**9
    first = int(round((flight.start or 0.0) * info.fps))
    stop = n if flight.end is None else min(n, int(round(flight.end * info.fps)))
    if first >= n:
        raise InputError(
            f"{flight.field_path}.start: {flight.start} s is past the end of {info.path} "
            f"({info.duration:.2f} s)"
        )
    readable = info.readable_frames
    # One frame short of the declared count is tolerated, as in decoding.
    if readable is not None and stop > readable + 1:
        end = math.floor(readable / info.fps * 100) / 100
        raise InputError(
            f"{truncated_message(info.path, readable, info.num_frames, info.fps)}; set end: {end:g} "
            f"(seconds) in {flight.field_path} to build the readable part"
        )
    return first, stop


def region_mask(flight: Flight, info: VideoInfo) -> np.ndarray | None:
    if flight.roi is None:
        return None
    mask = np.zeros((info.height, info.width), np.uint8)
    cv2.fillPoly(mask, [np.round(np.array(flight.roi)).astype(np.int32)], 255)
    return mask


