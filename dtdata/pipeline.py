"""The build: wires the stages for every flight of a recipe.

It only wires: each step below is one call of a stage runner in
:mod:`dtdata.stages`, which hands typed results (:mod:`dtdata.types`) on.
Per flight it resolves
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

import json
import logging
import time
from dataclasses import dataclass
from pathlib import Path

import pandas as pd
import pyarrow.parquet as pq

from dtdata.building import stage_cache
from dtdata.building.executor import (
    Interrupted,
    check_inputs,
    default_jobs,
    files_digest,
    flight_files,
    flight_key,
    recorded_key,
    run_tasks,
)
from dtdata.building.lock import BuildLock
from dtdata.building.output import (
    BuildFolder,
    first_missing,
    os_error_message,
    remove_created,
    write_json_atomic,
)
from dtdata.dataset.lane_maps import write_lanes_geojson
from dtdata.dataset.tables import tracks_meta_table, tracks_table
from dtdata.errors import InputError, OutputError, SchemaError
from dtdata.geometry.ground import camera_from_calibration
from dtdata.geometry.report import calibrate_flight
from dtdata.recipe import Flight, Recipe, load_recipe
from dtdata.stages.common import Progress, Timer, noop
from dtdata.stages.frames import frame_range, reference_image, region_mask
from dtdata.stages.manifest import flight_manifest
from dtdata.stages.positions import track_kinematics
from dtdata.stages.source import resolve_video
from dtdata.stages.tables import (
    add_geo,
    add_position_std,
    lanes_and_neighbours,
    lanes_manifest,
    picture_sampler,
    recording_meta,
    write_calibration,
)
from dtdata.stages.tracking import read_tracks, track_flight, tracking_key, tracks_info
from dtdata.validation import schema
from dtdata.validation.engine import validate_recording
from dtdata.video.decode import VideoInfo, probe
from dtdata.video.stabilize import transforms_table

__all__ = ["build", "BuildResult", "RecordingResult", "Progress", "resolve_flight", "reference_image"]

log = logging.getLogger(__name__)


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
    tasks, each writing its recording folder atomically. Every input file
    is checked before the build folder is made; a build that fails before
    any recording is written leaves no folder that it created. The build
    holds a lock in its folder (``.dtdata-lock``) while it runs, so a second
    build into the same folder is refused.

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
            (the first failure, after every other flight has finished), in
            one process and in a pool alike.
        OutputError: Another build is writing into the folder (naming its
            pid), or the folder cannot be written.
        Interrupted: Ctrl-C, or SIGTERM where the caller turns it into an
            interrupt (the CLI does): running flights were stopped, finished
            recordings kept; a new build builds the rest.

    Example:
        >>> build("recipes/demo.yaml", out="/tmp/demo")  # doctest: +SKIP
    """
    if not isinstance(recipe, Recipe):
        recipe = load_recipe(recipe)
    progress = progress or noop
    folder = BuildFolder(out if out is not None else recipe.output, dataset=recipe.name)
    for f in recipe.flights:
        folder.check_recording_slot(f.id)
    # Check every input before writing anything.
    check_inputs(recipe)
    created = first_missing(folder.path)
    try:
        folder.path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"{folder.path}: cannot create the output folder: {exc.strerror}") from None
    try:
        # The lock comes first: nothing in the folder is touched while another build writes it.
        with BuildLock(folder.path):
            folder.ensure()
            return _run_flights(recipe, folder, progress, jobs, executor, address, force)
    except Interrupted:
        raise
    except BaseException:
        if created is not None:
            remove_created(created, folder.path)
        raise


def _run_flights(
    recipe: Recipe,
    folder: BuildFolder,
    progress: Progress,
    jobs: int | None,
    executor: str,
    address: str | None,
    force: bool,
) -> BuildResult:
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
    try:
        outcomes = run_tasks(_flight_task, tasks, n_jobs, executor, address, progress)
    except Interrupted as exc:
        # Keep the dataset view in step with the recordings that did finish.
        try:
            folder.write_dataset_view(schema.TABLES + schema.EXTRA_TABLES)
        except (OutputError, OSError) as view_exc:
            log.warning("%s", view_exc)
        raise Interrupted(exc.signum, [*results, *exc.finished], exc.pending, folder.path) from None
    failures = []
    for fid, res, exc in outcomes:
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
    """One flight as a task for :func:`dtdata.building.executor.run_tasks`.

    A file system error while the flight is built (a full disk, a folder that
    cannot be written) becomes an :class:`OutputError` naming the flight and
    the file; the recording is staged, so its earlier version and every
    finished recording stay as they were. Cached stage results of the
    flight are dropped first where a file its stages read (imported
    detections or tracks, a model, the video) changed since they were made.
    """
    folder = BuildFolder(folder_path, dataset=recipe.name)
    flight = recipe.flight(flight_id)
    try:
        files = {k: v for k, v in flight_files(flight).items() if k != "truth"}
        stage_cache.bind_inputs(folder.cache, flight.id, files_digest(files, folder.cache))
        return _build_flight(recipe, flight, folder, progress or noop, key)
    except OSError as exc:
        raise OutputError(os_error_message(f"{flight.field_path} ({flight.id})", folder.path, exc)) from None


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
    flight, video, _ = resolve_video(flight, folder, noop)
    return flight, video, probe(video)


# -- one flight -------------------------------------------------------------------


def _build_flight(
    recipe: Recipe, flight: Flight, folder: BuildFolder, progress: Progress, key: str | None = None
) -> RecordingResult:
    timer = Timer()
    t0 = time.perf_counter()
    imported = None
    if flight.tracks is not None:
        imported = read_tracks(flight)
    if flight.video is None and flight.synthetic is None and imported is not None:
        video, truth = flight.tracks.path, flight.truth
        info = tracks_info(flight, imported)
    else:
        flight, video, truth = resolve_video(flight, folder, progress)
        info = probe(video)
    timer.add("synthesize+probe", t0)
    first, stop = frame_range(flight, info)
    if flight.reference_frame >= (info.num_frames or stop):
        raise InputError(
            f"{flight.field_path}.reference_frame: frame {flight.reference_frame} is past the end "
            f"of {video} ({info.num_frames} frames)"
        )
    cal, cal_report = calibrate_flight(flight, (info.width, info.height))
    roi_mask = region_mask(flight, info)

    # Registration, detection and tracking are the slow stages: their result
    # is cached under the build folder, keyed by everything they depend on,
    # so a change of smoothing or lanes re-runs only the later stages.
    stage_key = tracking_key(flight, video, folder)
    cached = stage_cache.load(folder.cache, flight.id, "tracking", stage_key)
    if cached is not None:
        transforms, tracked = cached
        reused = ("tracking",)
        log.info("%s: registration, detection and tracking reused from the cache", flight.id)
    else:
        reused = ()
        transforms, tracked = track_flight(
            flight, video, info, first, stop, roi_mask, cal, progress, timer, imported, folder
        )
        stage_cache.store(folder.cache, flight.id, "tracking", stage_key, (transforms, tracked))

    t0 = time.perf_counter()
    camera = camera_from_calibration(cal, (info.width, info.height), flight.view, flight.altitude, flight.pitch)
    inputs = track_kinematics(flight, tracked, cal, info, first, transforms, camera, exact_boxes=imported is not None)
    timer.add("kinematics", t0)

    t0 = time.perf_counter()
    num_frames = len(transforms)
    tracks = add_geo(tracks_table(inputs, info.fps), flight)
    tracks = add_position_std(tracks, cal, transforms)
    meta = tracks_meta_table(inputs, info.fps, flight.settings.smoothing.stationary_radius_m)
    if len(meta):
        meta["meanPositionStd"] = meta["trackId"].map(tracks.groupby("trackId")["positionStd"].mean())
    timer.add("tables", t0)
    t0 = time.perf_counter()
    # Imported tracks without a video have no picture to draw on or read lane lines from.
    ref_image = None if flight.video is None and flight.synthetic is None else reference_image(flight, video)
    picture = None if ref_image is None else picture_sampler(ref_image, cal)
    tracks, meta, lane_map = lanes_and_neighbours(flight, cal, inputs, tracks, meta, info.fps, picture)
    timer.add("lanes+neighbours", t0)
    t0 = time.perf_counter()
    rec = recording_meta(recipe, flight, info, cal, meta, tracks, transforms, first)
    rec["numLanes"] = len(lane_map.lanes) if lane_map.lanes else None
    with folder.stage(flight.id) as staging:
        for name, df in (("tracks", tracks), ("tracksMeta", meta), ("recordingMeta", rec)):
            pq.write_table(schema.to_arrow(name, df), staging / f"{name}.parquet")
        frames = pd.DataFrame(transforms_table(transforms, info.fps, first))
        pq.write_table(schema.to_arrow("frames", frames), staging / "frames.parquet")
        write_calibration(cal, cal_report, staging, ref_image, flight.roi)
        if lane_map.lanes:
            write_lanes_geojson(lane_map, staging / "lanes.geojson", flight.geo)
        report = validate_recording(staging)
        if not report.ok:
            raise SchemaError(f"{flight.field_path}: built tables break their schema:\n{report.to_text(limit=10)}")
        timer.add("write", t0)
        manifest = flight_manifest(recipe, flight, video, truth, info, cal, transforms, timer.timings, folder.cache)
        manifest["lanes"] = lanes_manifest(lane_map)
        manifest["flightKey"] = key
        manifest["stageKeys"] = {"tracking": stage_key}
        manifest["reusedStages"] = list(reused)
        manifest["calibration"].update(
            {k: cal_report[k] for k in ("looRmseM", "looMaxM", "roiSpan", "conditionNumber", "warnings")}
        )
        write_json_atomic(staging / "manifest.json", manifest)
    log.info("%s: %d tracks over %d frames", flight.id, len(meta), num_frames)
    return RecordingResult(flight.id, folder.path / flight.id, len(meta), num_frames, timer.timings, reused=reused)
