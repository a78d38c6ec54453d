"""Stage runner: tracked boxes to ground points and smoothed kinematics, per track."""

from __future__ import annotations

import dataclasses
import logging

import numpy as np
import pandas as pd

from dtdata.dataset.kinematics import smooth_track, travel_axis
from dtdata.dataset.tables import TrackInput
from dtdata.geometry.calibrate import Calibration, box_anchor, top_down_footprint
from dtdata.geometry.edges import reaches_below, resolve_edges, resolve_lengths, size_noise
from dtdata.geometry.ground import (
    CameraGeometry,
    fit_class,
    footprint_candidates,
    footprint_centres,
)
from dtdata.recipe import Flight
from dtdata.types import FrameTransform, TrackedBoxes
from dtdata.vehicles import CLASS_HEIGHT_M, VEHICLE_DIMS_M, classify_size
from dtdata.video.decode import (
    VideoInfo,
)

log = logging.getLogger(__name__)


# A measured position this far (m) from the smoothed path suggests an identity switch.
_ID_SWITCH_RESIDUAL_M = 2.0


# A box this close to the frame border (px, at least; or 1.2 % of the frame's
# longer side) is taken as cut: detectors lose a few pixels at the border
# (warping, masks), so a leaving vehicle's box stops short of the edge.
_BORDER_MARGIN_PX = 8


_BORDER_MARGIN_FRACTION = 0.012


# Consecutive whole boxes that mark a vehicle as fully in view (see settled).
_SETTLED_RUN = 5


# Imported boxes are cut when they reach the outermost pixel (boxes clipped to
# [0, w-1] x [0, h-1] or to [0, w] x [0, h]).
_EXACT_BORDER_PX = 0.01


def cut_by_border(boxes_frame: np.ndarray, info: VideoInfo, exact: bool = False) -> np.ndarray:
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


def track_kinematics(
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
    cut = cut_by_border(tracked.boxes_frame, info, exact=exact_boxes)
    whole = ~cut
    degraded_frames = np.array([not t.ok for t in transforms])
    nadir = np.array([(info.width - 1) / 2.0, (info.height - 1) / 2.0])
    # Seen obliquely, a box whose bottom edge reaches into a nearer vehicle's box holds a strip of it.
    below = reaches_below(tracked) if flight.view == "oblique" else np.zeros(len(tracked.frame), bool)
    out: list[TrackInput] = []
    ids = np.unique(tracked.track_id)
    # Final ids follow the order in which tracks first appear.
    by_first = sorted(ids, key=lambda i: (tracked.frame[tracked.track_id == i].min(), i))
    next_id = 1
    measured = []
    for tid in by_first:
        sel = settled(tracked.track_id == tid, whole, run=1 if exact_boxes else _SETTLED_RUN)
        # A short track from the tracker is likely spurious; an imported one is
        # kept whole, down to a single box in view.
        if sel.sum() < (1 if exact_boxes else tr.min_track_frames):
            continue
        frames = tracked.frame[sel] - first
        ground, boxes_ref, fitted, noise, fallback = ground_points(
            flight, tracked.boxes_ref[sel], frames, cal, camera, nadir, fps, below[sel]
        )
        measured.append((tid, sel, frames, ground, boxes_ref, fitted, noise, fallback))
    # Sideways is measured across the road's direction (a track that is mostly a lane change has its own tilted).
    axis = travel_axis([m[3] for m in measured])
    for tid, sel, frames, ground, boxes_ref, fitted, noise, fallback in measured:
        kin = smooth_track(
            frames, ground, fps, sm.method, sm.position_noise_m, sm.jerk_std, sm.window, sm.outlier_m, noise,
            lateral_jerk_std=sm.lateral_jerk_std, travel_axis=axis,
        )
        n = len(kin.frames)
        pos = frames - kin.frames[0]
        if fallback.any():
            # A box whose footprint could not be fitted measured no footprint: flag its row as one the
            # smoother filled in (its box centre counted only as a loose measurement).
            interpolated = kin.interpolated.copy()
            interpolated[pos[fallback]] = True
            kin = dataclasses.replace(kin, interpolated=interpolated)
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


def resolved_anchor(flight: Flight) -> str:
    """The anchor rule of a flight: ``auto`` is ``footprint`` (the most accurate in either view)."""
    anchor = flight.settings.anchor
    return "footprint" if anchor == "auto" else anchor


def ground_points(
    flight: Flight,
    boxes_ref: np.ndarray,
    frames: np.ndarray,
    cal: Calibration,
    camera: CameraGeometry | None,
    nadir: np.ndarray,
    fps: float,
    reaches_below: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, tuple[float, float, str | None] | None, np.ndarray | None, np.ndarray]:
    """Ground positions of one track's boxes by the flight's anchor rule.

    ``reaches_below`` marks the boxes whose bottom edge reaches into a
    nearer vehicle's box (see :func:`resolve_edges`). Returns the ground
    points (N, 2), the boxes to measure the size from (footprints of the
    cuboid parallax for a top-down ``center``), for ``footprint`` the
    fitted (length, width, class: None to class by that size) and each
    position's noise (None otherwise), and (N,) True where the footprint
    fit failed: those boxes fall back to their centre on the ground, with
    a noise of ``_FALLBACK_NOISE_M``. The footprint fit never raises: a
    camera or boxes it cannot work with make every box fall back.
    """
    anchor = resolved_anchor(flight)
    none = np.zeros(len(frames), bool)
    if anchor == "footprint" and camera is not None:
        try:
            with np.errstate(all="ignore"):
                return _footprint_points(flight, boxes_ref, frames, cal, camera, fps, reaches_below)
        except (np.linalg.LinAlgError, ValueError) as exc:
            log.warning("%s: the footprint fit failed (%s); positions of this track are box centres", flight.id, exc)
            start = cal.to_ground(box_anchor(boxes_ref, "center", flight.view))
            length, width = _size_on_ground(boxes_ref, cal, None)
            noise = np.full(len(frames), _FALLBACK_NOISE_M)
            return start, boxes_ref, (length, width, None), noise, np.ones(len(frames), bool)
    plain = "center" if anchor == "footprint" else anchor
    anchors = box_anchor(boxes_ref, plain, flight.view)
    if flight.view == "top-down" and plain == "center":
        # Roofs sit farther from the nadir than footprints: undo the parallax
        # with the height typical of the vehicle's class.
        length, width = _size_on_ground(boxes_ref, cal, None)
        height = CLASS_HEIGHT_M[classify_size(length, width)]
        boxes_ref = top_down_footprint(boxes_ref, nadir, height, flight.altitude)
        anchors = box_anchor(boxes_ref, "center", flight.view)
    return cal.to_ground(anchors), boxes_ref, None, None, none


# Noise (m) of a position that falls back to the box centre because its footprint fit failed.
_FALLBACK_NOISE_M = 2.0


def _footprint_points(
    flight: Flight,
    boxes_ref: np.ndarray,
    frames: np.ndarray,
    cal: Calibration,
    camera: CameraGeometry,
    fps: float,
    reaches_below: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, tuple[float, float, str | None], np.ndarray, np.ndarray]:
    """The ``footprint`` anchor of :func:`ground_points`; boxes no fit explains keep their centre, flagged."""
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
    xy, dims = resolve_edges(fits, reaches_below, boxes_ref, frames)
    xy, dims = resolve_lengths(camera, boxes_u, boxes_ref, frames, heading, xy, dims)
    failed = fits.failed | ~np.isfinite(xy).all(axis=1) | ~np.isfinite(dims).all(axis=1)
    if failed.all():
        raise ValueError(f"no box of {len(frames)} could be fitted")
    if failed.any():
        xy, dims = xy.copy(), dims.copy()
        xy[failed] = start[failed]
        dims[failed] = np.median(dims[~failed], axis=0)
    length, width = (float(v) for v in np.median(dims[:, :2], axis=0))
    noise = size_noise(dims, sm.position_noise_m)
    noise[failed] = _FALLBACK_NOISE_M
    return xy, boxes_ref, (length, width, cls), noise, failed


def settled(mine: np.ndarray, whole: np.ndarray, run: int = _SETTLED_RUN) -> np.ndarray:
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
