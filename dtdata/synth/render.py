"""Render a synthetic drone flight: video, exact truth, MOT boxes and a recipe.

Ground frame: metres, right-handed, x along the road, y across it, z up,
road surface at z = 0, origin on the road centre line where the frame-0
camera's optical axis meets the road (straight below it for pitch 90).
The camera looks across the road towards +y with image u along +x; an
oblique camera stands back from the road along -y, at
``y = -altitude / tan(pitch)``. Traffic towards +x uses the y < 0 side.

A curved road (``spec.road == "curved"``) leaves the origin heading +x and
turns towards +y on a circle of ``spec.radius``; the road, the traffic and
the ranges along the road are then in road coordinates (s, n) of
:mod:`dtdata.synth.shape`, mapped to the ground frame for drawing and truth.
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import os
import time as _time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from dtdata.synth.camera import Camera
from dtdata.synth.drawing import draw_vehicles, project_vehicles
from dtdata.synth.encode import VideoWriter
from dtdata.synth.gcps import GCP, select_gcps
from dtdata.synth.ground import build_ground, far_distance
from dtdata.synth.motion import CameraPath
from dtdata.synth.recipe_file import recipe_dict, write_recipe
from dtdata.synth.road import RoadLayout
from dtdata.synth.sensor import SensorNoise
from dtdata.synth.shape import SEAM_GAP, RoadShape
from dtdata.synth.spec import SynthSpec
from dtdata.synth.traffic import TrafficSim
from dtdata.synth.truth import TruthWriter
from dtdata.synth.vehicles import MOT_CLASS_IDS

log = logging.getLogger(__name__)

WARM_UP_SECONDS = 20.0
MAX_SIM_STEP = 0.02
_MAX_PATH_SAMPLES = 40
_VEHICLE_TOP = 4.0


@dataclass(frozen=True, eq=False)
class SynthResult:
    """What :func:`render_flight` wrote.

    Attributes:
        out_dir: The output folder.
        video: ``video.mp4``.
        truth: ``truth.parquet``.
        gt: ``gt.txt`` (MOTChallenge).
        recipe: ``recipe.yaml``.
        gcps: ``((u, v), (x, y))`` pairs as written to the recipe.
        num_frames: Frames in the video.
        fps: Frame rate.
        resolution: ``(width, height)``.
        camera: The reference (frame-0) camera.
        road: The road's lanes and markings, in road coordinates.
        shape: The road's centre line (straight, or curved with its radius).
    """

    out_dir: Path
    video: Path
    truth: Path
    gt: Path
    recipe: Path
    gcps: tuple[GCP, ...]
    num_frames: int
    fps: float
    resolution: tuple[int, int]
    camera: Camera
    road: RoadLayout
    shape: RoadShape


def reference_camera(spec: SynthSpec) -> tuple[Camera, tuple[float, float, float]]:
    """The frame-0 camera of ``spec`` and its centre in world metres."""
    pitch = spec.camera_pitch
    back = 0.0 if pitch >= 90.0 else spec.altitude / math.tan(math.radians(pitch))
    position = (0.0, -back, spec.altitude)
    return Camera.from_pose(spec.resolution, position, pitch), position


def _path_times(seconds: float) -> np.ndarray:
    n = int(min(max(math.ceil(seconds / 0.5), 2), _MAX_PATH_SAMPLES))
    return np.linspace(0.0, seconds, n + 1)


def visible_road_range(
    road: RoadLayout, cameras: list[Camera], max_distance: float, shape: RoadShape | None = None
) -> tuple[float, float]:
    """x range of the road (and of vehicle tops over it) that any of ``cameras`` sees.

    On a curved road (``shape``) the range is in s, arc length along the
    centre line, and lies within ``(-pi R, pi R)``.
    """
    xs = np.arange(-max_distance, max_distance + 1.0, 1.0)
    limits = None if shape is None else shape.s_limits
    if limits is not None:
        xs = xs[(xs > limits[0]) & (xs < limits[1])]
    ys = np.linspace(-road.paved_half_width, road.paved_half_width, 9)
    gx, gy = np.meshgrid(xs, ys)
    if limits is not None:
        wx, wy = shape.to_world(gx.ravel(), gy.ravel())  # type: ignore[union-attr]
        ground = np.c_[wx, wy]
    else:
        ground = np.c_[gx.ravel(), gy.ravel()]
    along = np.tile(gx.ravel(), 2)
    pts = np.concatenate([np.c_[ground, np.full(gx.size, z)] for z in (0.0, _VEHICLE_TOP)])
    lo, hi = math.inf, -math.inf
    for cam in cameras:
        w, h = cam.resolution
        depth = cam.to_camera(pts)[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            px = cam.project(pts)
        seen = (
            (depth > 0.1)
            & (px[:, 0] >= -0.5)
            & (px[:, 0] <= w - 0.5)
            & (px[:, 1] >= -0.5)
            & (px[:, 1] <= h - 0.5)
        )
        if np.any(seen):
            lo, hi = min(lo, float(along[seen].min())), max(hi, float(along[seen].max()))
    if not math.isfinite(lo):
        raise ValueError("the camera does not see the road")
    if limits is not None:
        return max(lo - 2.0, limits[0]), min(hi + 2.0, limits[1])
    return lo - 2.0, hi + 2.0


def _substeps(fps: float) -> int:
    return max(1, math.ceil((1.0 / fps) / MAX_SIM_STEP - 1e-9))


def render_flight(
    spec: SynthSpec,
    out_dir: str | Path,
    progress: Callable[[int, int], None] | None = None,
    dataset_name: str | None = None,
    flight_id: str = "synth",
    orthophoto_m_per_px: float | None = None,
) -> SynthResult:
    """Render a synthetic flight into ``out_dir``.

    Writes ``video.mp4`` (H.264), ``truth.parquet`` (exact per-frame truth),
    ``gt.txt`` (MOTChallenge boxes) and ``recipe.yaml`` (a recipe that builds
    the flight from the video with GCPs from road markings). Frames are made
    and encoded one at a time; each file is written under a temporary name
    and renamed when complete. A folder that holds files of these names is
    refused unless synth wrote them (its ``truth.parquet`` carries the synth
    spec), so a user's ``video.mp4`` is never overwritten; a folder made for
    a render that fails or is interrupted is removed again.

    Args:
        spec: What to render.
        out_dir: Output folder, created if needed.
        progress: Called as ``progress(done_frames, total_frames)`` after each frame.
        dataset_name: ``dataset.name`` in the recipe; default
            ``synth-<altitude>m-<view>-<density>-s<seed>``.
        flight_id: The flight id in the recipe.
        orthophoto_m_per_px: Also write ``orthophoto.tif``, a GeoTIFF of the
            empty ground (no vehicles) in the scene's metric frame at this
            pixel size, in the light of another time of day
            (:func:`write_ground_orthophoto`).

    Returns:
        Paths, GCPs, frame count and the reference camera.

    Raises:
        UsageError: ``out_dir`` is a file, is below a file, or holds a
            user's files of the names above.

    Example:
        >>> import tempfile
        >>> res = render_flight(SynthSpec(seconds=0.5, resolution=(320, 180)), tempfile.mkdtemp())
        >>> res.num_frames, res.video.name
        (15, 'video.mp4')
    """
    started = _time.perf_counter()
    out = Path(out_dir)
    created = _make_output_folder(out)
    try:
        return _render_flight(spec, out, progress, dataset_name, flight_id, started, orthophoto_m_per_px)
    except BaseException:
        # Interrupted or failed: a folder made for this render goes again (once empty).
        if created:
            with contextlib.suppress(OSError):
                out.rmdir()
        raise


#: The files :func:`render_flight` writes.
OUTPUT_FILES = ("video.mp4", "truth.parquet", "gt.txt", "recipe.yaml", "orthophoto.tif")


def _written_by_synth(out: Path) -> bool:
    """Whether ``out`` is a folder that synth wrote before (its truth.parquet carries the synth spec)."""
    import pyarrow.parquet as pq

    try:
        meta = pq.read_schema(out / "truth.parquet").metadata or {}
    except Exception:  # noqa: BLE001 - pyarrow raises several types; unreadable is not synth's
        return False
    return b"dtdata.synth.spec" in meta


def _make_output_folder(out: Path) -> bool:
    """Check the output folder and create it; True where it was made here.

    Raises:
        UsageError: ``out`` is a file or below one, or holds files of the
            names synth writes that synth did not write (a user's video.mp4).
    """
    from dtdata.building.output import check_parents
    from dtdata.errors import OutputError, UsageError

    if out.exists() and not out.is_dir():
        raise UsageError(f"{out}: is a file; expected a folder for the synthetic flight (--out)")
    check_parents(out, "synthetic flight (--out)")
    existing = [n for n in OUTPUT_FILES if (out / n).exists()]
    if existing and not _written_by_synth(out):
        raise UsageError(
            f"{out}: holds {', '.join(existing)}, not written by dtdata synth; it would be overwritten. "
            "Expected a new or empty folder, or one synth wrote (choose another --out)"
        )
    if out.is_dir():
        return False
    try:
        out.mkdir(parents=True)
    except OSError as exc:
        raise OutputError(f"{out}: cannot create the folder: {exc.strerror or exc}") from None
    return True


def _render_flight(
    spec: SynthSpec,
    out: Path,
    progress: Callable[[int, int], None] | None,
    dataset_name: str | None,
    flight_id: str,
    started: float,
    orthophoto_m_per_px: float | None = None,
) -> SynthResult:
    seeds = np.random.SeedSequence(spec.seed).spawn(6)
    rng_camera, rng_road, rng_ground, rng_traffic, rng_noise, rng_gcp = (
        np.random.default_rng(s) for s in seeds
    )

    ref, position = reference_camera(spec)
    path = CameraPath.create(ref, position, spec.camera_pitch, spec.jitter, rng_camera)
    cameras = [ref] + [path.camera_at(float(t)) for t in _path_times(spec.seconds)[1:]]
    far = far_distance(spec.altitude)
    # On a curved road every range along the road below is in s (arc length), not x.
    shape = RoadShape(spec.radius)
    ref_range = visible_road_range(
        RoadLayout(spec.lanes_per_direction, (0.0, 0.0), (0.0, 0.0)), [ref], far, shape
    )
    road = RoadLayout.create(spec.lanes_per_direction, ref_range, rng_road)
    x_visible = visible_road_range(road, cameras, far, shape)
    ground = build_ground(road, cameras, spec.altitude, rng_ground, shape)
    substeps = _substeps(spec.fps)
    limits = shape.s_limits
    sim = TrafficSim(
        road,
        spec.density_per_km,
        x_visible,
        1.0 / (spec.fps * substeps),
        WARM_UP_SECONDS,
        rng_traffic,
        red_light=None
        if spec.red_light is None
        else (0.5 * (ref_range[0] + ref_range[1]), *spec.red_light),
        x_limits=None if limits is None else (limits[0] + SEAM_GAP, limits[1] - SEAM_GAP),
    )
    if limits is not None and min(x_visible[0] - limits[0], limits[1] - x_visible[1]) < SEAM_GAP:
        log.warning(
            "the camera sees the far side of the %g m ring road, where vehicles enter and leave the traffic",
            spec.radius,
        )
    noise = SensorNoise(spec.resolution, spec.noise, rng_noise)
    gcps = select_gcps(road, ref, ref_range, spec.gcp_noise_px, rng_gcp, shape=shape)
    log.debug(
        "scene ready in %.2f s; road seen over %s in [%.1f, %.1f] m",
        _time.perf_counter() - started,
        "x" if shape.straight else "s",
        *x_visible,
    )

    final = {name: out / name for name in ("video.mp4", "truth.parquet", "gt.txt", "recipe.yaml")}
    if orthophoto_m_per_px is not None:
        final["orthophoto.tif"] = out / "orthophoto.tif"
    partial = {name: out / f".{name}.partial" for name in final}
    metadata = {
        "dtdata.synth.spec": json.dumps({**spec.to_dict(), "camera_pitch": spec.camera_pitch}),
        "dtdata.synth.camera": json.dumps(ref.to_dict()),
        "dtdata.synth.mot_classes": json.dumps(MOT_CLASS_IDS),
        "dtdata.synth.road": json.dumps(_road_metadata(road, shape)),
    }
    n = spec.num_frames
    try:
        with (
            VideoWriter(partial["video.mp4"], spec.resolution, spec.fps, spec.crf) as video,
            TruthWriter(partial["truth.parquet"], partial["gt.txt"], metadata) as truth,
        ):
            for frame in range(n):
                t = frame / spec.fps
                cam = path.camera_at(t)
                on_road = sim.snapshot()
                state = shape.world_state(on_road)
                boxes = project_vehicles(cam, state)
                image = ground.render(cam)
                draw_vehicles(image, cam, state, boxes)
                noise.apply(image)
                video.write(image)
                lateral = None if shape.straight else on_road.y
                truth.add(frame, t, state, boxes, ref, road, lateral=lateral)
                if progress is not None:
                    progress(frame + 1, n)
                if frame + 1 < n:
                    sim.run_steps(substeps)
        if orthophoto_m_per_px is not None:
            write_ground_orthophoto(partial["orthophoto.tif"], ground, orthophoto_m_per_px)
        name = dataset_name or spec.default_dataset_name()
        write_recipe(
            partial["recipe.yaml"], recipe_dict(name, flight_id, spec.altitude, spec.view, gcps)
        )
        for key in final:
            os.replace(partial[key], final[key])
    finally:
        for p in partial.values():
            p.unlink(missing_ok=True)
    log.info(
        "rendered %d frames (%dx%d, %d vehicles) in %.1f s",
        n,
        spec.resolution[0],
        spec.resolution[1],
        truth.num_tracks,
        _time.perf_counter() - started,
    )
    return SynthResult(
        out_dir=out,
        video=final["video.mp4"],
        truth=final["truth.parquet"],
        gt=final["gt.txt"],
        recipe=final["recipe.yaml"],
        gcps=gcps,
        num_frames=n,
        fps=spec.fps,
        resolution=spec.resolution,
        camera=ref,
        road=road,
        shape=shape,
    )


def _road_metadata(road: RoadLayout, shape: RoadShape) -> dict[str, object]:
    """The ``dtdata.synth.road`` metadata of the truth table."""
    meta: dict[str, object] = {
        "lanes_per_direction": road.lanes_per_direction,
        "lane_width_m": 3.5,
        "lanes_half_width_m": road.lanes_half_width,
        "laneIndex": "1 to 2N in order of increasing y; traffic towards +x in lanes 1 to N",
    }
    if not shape.straight:
        meta["laneIndex"] = (
            "1 to 2N in order of increasing n (offset to the left of the centre line); "
            "traffic towards +s in lanes 1 to N"
        )
        meta.update({"shape": "curved", "radius_m": shape.radius})
    return meta


def write_ground_orthophoto(path: Path, ground, m_per_px: float) -> Path:  # noqa: ANN001
    """The scene's empty ground as a GeoTIFF in its metric frame, ``m_per_px`` a pixel.

    Each pixel comes from the finest ground level that covers it (the levels
    of an oblique view reach further the coarser they are), and the picture
    is lit as at another time of day (warmer, flatter light, a little haze),
    so that matching it to the video is not matching a picture to itself.
    """
    from dtdata.geometry.orthophoto import write_orthophoto

    levels = [lv for lv in ground.levels if lv.grid.width > 1]
    x0 = min(lv.grid.x_min for lv in levels)
    x1 = max(lv.grid.x_max for lv in levels)
    y0 = min(lv.grid.y_min for lv in levels)
    y1 = max(lv.grid.y_max for lv in levels)
    w, h = int((x1 - x0) / m_per_px) + 1, int((y1 - y0) / m_per_px) + 1
    if w * h > 100_000_000:
        raise ValueError(f"orthophoto of {w}x{h} px at {m_per_px:g} m a pixel is too large; choose a larger pixel")
    # Output pixel (c, r) has its centre at (x0 + c * m, y1 - r * m).
    to_map = np.array([[m_per_px, 0.0, x0], [0.0, -m_per_px, y1]])
    out = np.zeros((h, w, 3), np.uint8)
    for lv in sorted(levels, key=lambda lv: lv.grid.px_per_m):  # coarsest first, finer ones on top
        g = lv.grid
        # Output pixel -> level pixel: c_l = (x - x_min) * s, r_l = (y_max - y) * s.
        A = np.array([[m_per_px * g.px_per_m, 0.0, (x0 - g.x_min) * g.px_per_m],
                      [0.0, m_per_px * g.px_per_m, (g.y_max - y1) * g.px_per_m]])  # fmt: skip
        src = lv.image
        if m_per_px * g.px_per_m > 1.5:  # shrink first, so the warp does not alias
            k = m_per_px * g.px_per_m
            small = cv2.resize(src, (max(1, round(g.width / k)), max(1, round(g.height / k))), interpolation=cv2.INTER_AREA)
            sx, sy = small.shape[1] / g.width, small.shape[0] / g.height
            A = np.array([[A[0, 0] * sx, 0.0, (A[0, 2] + 0.5) * sx - 0.5], [0.0, A[1, 1] * sy, (A[1, 2] + 0.5) * sy - 0.5]])
            src = small
        warped = cv2.warpAffine(src, A, (w, h), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP, borderValue=(0, 0, 0))
        inside = cv2.warpAffine(np.full(src.shape[:2], 255, np.uint8), A, (w, h), flags=cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP) > 0
        out[inside] = warped[inside]
    lit = out.astype(np.float32) * np.array([0.86, 0.98, 1.08], np.float32)
    lit = 255.0 * (lit / 255.0).clip(0, 1) ** 1.15 * 0.88 + 18.0
    return write_orthophoto(path, lit.clip(0, 255).astype(np.uint8), to_map)
