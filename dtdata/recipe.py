"""Recipes: YAML validated against ``schemas/recipe.schema.json``, then typed.

A recipe names a dataset, its output folder, default processing settings and
a list of flights. Loading checks the YAML against the JSON Schema (unknown
keys, wrong types, ranges), then the things a schema cannot say (one of
``video``/``synthetic``, unique flight ids, usable GCPs), and raises
:class:`~dtdata.errors.RecipeError` naming the file, the field path and what
was expected.

Example:
    >>> from dtdata.recipe import load_recipe
    >>> recipe = load_recipe("recipes/demo.yaml")  # doctest: +SKIP
    >>> recipe.flights[0].id  # doctest: +SKIP
    'demo01'
"""

from __future__ import annotations

import dataclasses
import datetime
import hashlib
import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from dtdata.dataset.stationary import STATIONARY_RADIUS_M
from dtdata.errors import CalibrationError, RecipeError
from dtdata.geometry.calibrate import gcp_geometry_problems
from dtdata.geometry.gcps import GeoFrame, layout_from_distances, mirrored
from dtdata.geometry.lens import Lens
from dtdata.recipe_reading import check_schema, load_yaml
from dtdata.synth.spec import SynthSpec

__all__ = [
    "DetectorSettings",
    "TrackerSettings",
    "SmoothingSettings",
    "StabilizationSettings",
    "Settings",
    "GCP",
    "LaneSpec",
    "Location",
    "Flight",
    "TrackImport",
    "Recipe",
    "load_recipe",
    "parse_recipe",
]


@dataclass(frozen=True)
class DetectorSettings:
    """Built-in motion detector settings (see docs/recipe.md)."""

    name: str = "motion"
    scale: str | float = 1.0
    background_frames: int = 41
    threshold: float = 30.0
    min_area_px: float = 60.0
    max_area_fraction: float = 0.05
    morph_kernel_px: int = 3
    low_threshold: float = 12.0
    background: str = "mode"
    min_area_m2: float = 1.0
    max_vehicle_width_m: float = 3.0
    max_car_length_m: float = 6.5
    update_seconds: float = 60.0
    shadow_suppression: bool = True
    shadow_low: float = 0.45
    shadow_high: float = 0.9
    hold_seconds: float = 30.0
    model: str | None = None
    class_map: dict[str, str | None] | None = None
    class_names: tuple[str, ...] | None = None
    score_threshold: float | None = None
    nms_iou: float = 0.45
    tile_size: int | None = None
    tile_overlap: float = 0.2
    path: str | None = None
    format: str | None = None
    space: str = "frame"
    cache: bool = True


@dataclass(frozen=True)
class TrackerSettings:
    """Tracker name and parameters (see docs/recipe.md); each tracker uses its own."""

    name: str = "bytetrack"
    iou_threshold: float = 0.1
    max_age: int = 10
    min_hits: int = 3
    min_track_frames: int = 10
    gate_m: float | None = None
    high_score: float = 0.3
    low_score: float = 0.1
    second_iou_threshold: float = 0.3
    delta_t: int = 3
    inertia: float = 0.2
    appearance_weight: float = 0.5
    max_appearance_distance: float = 0.3
    feature_momentum: float = 0.9
    reid_model: str | None = None
    merge_fragments: bool = True

    def params(self) -> dict[str, Any]:
        """Keyword arguments for :func:`dtdata.track.make_tracker` (unset options left out)."""
        skip = {"name", "min_track_frames"}
        return {k: v for k, v in dataclasses.asdict(self).items() if k not in skip and v is not None}


@dataclass(frozen=True)
class SmoothingSettings:
    """Trajectory smoothing settings (see docs/recipe.md)."""

    method: str = "rts"
    position_noise_m: float = 0.15
    jerk_std: float = 0.1
    lateral_jerk_std: float = 1.0
    window: int = 5
    outlier_m: float = 1.0
    stationary_radius_m: float = STATIONARY_RADIUS_M


@dataclass(frozen=True)
class StabilizationSettings:
    """Frame-to-reference registration settings (see docs/recipe.md)."""

    enabled: bool = True
    max_width_px: int = 960
    max_features: int = 800
    ransac_px: float = 2.0
    features_in_roi: bool = True
    min_inliers: int = 12
    max_error_px: float = 1.5
    min_coverage: float = 0.1
    max_degraded_fraction: float = 0.5


@dataclass(frozen=True)
class Settings:
    """Processing settings of one flight: the recipe defaults plus overrides."""

    detector: DetectorSettings = field(default_factory=DetectorSettings)
    tracker: TrackerSettings = field(default_factory=TrackerSettings)
    smoothing: SmoothingSettings = field(default_factory=SmoothingSettings)
    stabilization: StabilizationSettings = field(default_factory=StabilizationSettings)
    anchor: str = "auto"

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form, used for hashing and provenance."""
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class GCP:
    """A ground control point: reference-frame pixel and ground position in metres.

    GCPs given as latitude/longitude keep them in ``lat``/``lon``; ``world``
    is then their position in the flight's local metric frame.
    """

    pixel: tuple[float, float]
    world: tuple[float, float]
    id: str | None = None
    lat: float | None = None
    lon: float | None = None


@dataclass(frozen=True)
class Georeference:
    """GCPs found by matching the reference frame to an orthophoto (``georeference:`` of a flight).

    Attributes:
        orthophoto: A GeoTIFF of the site, north up, in a projected map frame (metres) or WGS84 degrees.
        min_inliers: Fewest feature matches on the ground plane to accept the match.
        report: The match's figures once it has run (matches, inliers, RMS, coverage).
    """

    orthophoto: Path
    min_inliers: int = 30
    report: dict | None = field(default=None, compare=False)


@dataclass(frozen=True)
class LaneSpec:
    """Lanes declared for a flight, as written in the recipe.

    Attributes:
        space: ``ground`` (metres) or ``reference`` (reference-frame pixels,
            mapped to the ground with the flight's calibration).
        centerlines: (id or None, points, width) per lane, points ordered in
            the driving direction.
        markings: Per carriageway, its marking lines across the road in
            order, each ordered in that carriageway's driving direction.
        hysteresis_m, hysteresis_s: Lane-change hysteresis.
    """

    space: str = "ground"
    centerlines: tuple[tuple[int | None, tuple[tuple[float, float], ...], float], ...] = ()
    markings: tuple[tuple[tuple[tuple[float, float], ...], ...], ...] = ()
    hysteresis_m: float = 0.3
    hysteresis_s: float = 0.5


@dataclass(frozen=True)
class Location:
    """Where and when a flight was made; lands in recordingMeta."""

    id: str | None = None
    speed_limit_kmh: float | None = None
    date: str | None = None
    start_time: str | None = None


@dataclass(frozen=True)
class TrackImport:
    """Tracks made by another tool, read instead of detecting and tracking."""

    path: Path
    format: str
    space: str = "reference"


@dataclass(frozen=True)
class Flight:
    """One flight of the recipe, with paths resolved against the recipe file."""

    id: str
    index: int
    altitude: float
    view: str
    settings: Settings
    video: Path | None = None
    synthetic: SynthSpec | None = None
    truth: Path | None = None
    start: float | None = None
    end: float | None = None
    reference_frame: int = 0
    roi: tuple[tuple[float, float], ...] | None = None
    gcps: tuple[GCP, ...] = ()
    location: Location = field(default_factory=Location)
    lanes: LaneSpec | None = None
    geo: GeoFrame | None = None
    gcp_distances: tuple[tuple[str, str, float, float], ...] = ()
    lens: Lens | None = None
    pitch: float | None = None
    tracks: TrackImport | None = None
    frame_size: tuple[int, int] | None = None
    fps: float | None = None
    gcp_fit: str = "least-squares"
    gcp_ransac_m: float = 1.0
    gcp_max_rmse_m: float | None = None
    georeference: Georeference | None = None

    @property
    def field_path(self) -> str:
        """The recipe field path of this flight, e.g. ``flights[1]``."""
        return f"flights[{self.index}]"


@dataclass(frozen=True)
class Recipe:
    """A validated recipe."""

    path: Path | None
    name: str
    output: Path
    description: str
    flights: tuple[Flight, ...]
    sha256: str

    def flight(self, flight_id: str) -> Flight:
        """Return the flight with this id."""
        for f in self.flights:
            if f.id == flight_id:
                return f
        raise KeyError(flight_id)


def load_recipe(path: str | Path) -> Recipe:
    """Read and validate a recipe YAML file.

    Args:
        path: The recipe file. Relative paths inside it (video, truth,
            output) are resolved against the folder holding it.

    Returns:
        The typed, validated recipe.

    Raises:
        RecipeError: The file is missing, is not YAML, or breaks the schema.

    Example:
        >>> recipe = load_recipe("recipes/demo.yaml")  # doctest: +SKIP
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise RecipeError(f"{path}: recipe file not found") from None
    except OSError as exc:
        raise RecipeError(f"{path}: cannot read recipe: {exc.strerror}") from None
    try:
        data = load_yaml(raw.decode("utf-8"), str(path))
    except UnicodeDecodeError:
        raise RecipeError(f"{path}: not a UTF-8 text file; expected a YAML recipe") from None
    except yaml.YAMLError as exc:
        where = ""
        mark = getattr(exc, "problem_mark", None)
        if mark is not None:
            where = f" at line {mark.line + 1}, column {mark.column + 1}"
        problem = getattr(exc, "problem", None) or str(exc)
        raise RecipeError(f"{path}: invalid YAML{where}: {problem}") from None
    return parse_recipe(data, base_dir=path.parent, source=str(path), sha256=_sha256(raw))


def parse_recipe(
    data: Any,
    base_dir: str | Path = ".",
    source: str = "<recipe>",
    sha256: str | None = None,
) -> Recipe:
    """Validate already-parsed recipe data and build the typed recipe.

    Args:
        data: The recipe as loaded from YAML (dicts, lists, scalars).
        base_dir: Folder against which relative paths are resolved.
        source: Name used in error messages (usually the file path).
        sha256: Hash of the recipe bytes; computed from ``data`` if omitted.

    Raises:
        RecipeError: Naming ``source``, the field path and what was expected.
    """
    check_schema(data, source)
    base_dir = Path(base_dir)
    defaults = _settings_from(data.get("defaults", {}), Settings())
    flights = tuple(
        _flight_from(item, i, defaults, base_dir, source)
        for i, item in enumerate(data["flights"])
    )
    seen: dict[str, int] = {}
    for f in flights:
        if f.id in seen:
            raise RecipeError(
                f"{source}: {f.field_path}.id: flight id '{f.id}' is already used by "
                f"flights[{seen[f.id]}]; expected a unique id per flight"
            )
        seen[f.id] = f.index
    ds = data["dataset"]
    if sha256 is None:
        sha256 = _sha256(json.dumps(data, sort_keys=True, default=str).encode())
    return Recipe(
        path=Path(source) if source != "<recipe>" else None,
        name=ds["name"],
        output=(base_dir / ds.get("output", "build")),
        description=ds.get("description", ""),
        flights=flights,
        sha256=sha256,
    )


# -- schema check -------------------------------------------------------------


# -- typed objects --------------------------------------------------------------


def _merge(cls: type, base: Any, data: Mapping[str, Any] | None) -> Any:
    if not data:
        return base
    return dataclasses.replace(base, **dict(data))


def _settings_from(data: Mapping[str, Any], base: Settings) -> Settings:
    return Settings(
        detector=_merge(DetectorSettings, base.detector, data.get("detector")),
        tracker=_merge(TrackerSettings, base.tracker, data.get("tracker")),
        smoothing=_merge(SmoothingSettings, base.smoothing, data.get("smoothing")),
        stabilization=_merge(StabilizationSettings, base.stabilization, data.get("stabilization")),
        anchor=data.get("anchor", base.anchor),
    )


def _flight_from(
    d: Mapping[str, Any], index: int, defaults: Settings, base_dir: Path, source: str
) -> Flight:
    where = f"{source}: flights[{index}]"
    has_video, has_synth = "video" in d, "synthetic" in d
    tracks = None
    if "tracks" in d:
        t = d["tracks"]
        tracks = TrackImport(
            path=base_dir / t["path"], format=t["format"], space=t.get("space", "frame" if has_video else "reference")
        )
        if has_synth:
            raise RecipeError(f"{where}.tracks: imported tracks go with a 'video' or with no video, not with 'synthetic'")
        if not has_video:
            if tracks.space != "reference":
                raise RecipeError(f"{where}.tracks.space: without a video the tracks must be in 'reference' pixels")
            for key in ("frame_size", "fps"):
                if key not in d:
                    raise RecipeError(f"{where}.{key}: required for a flight of imported tracks without a video")
    tracks_only = tracks is not None and not has_video
    if has_video == has_synth and not tracks_only:
        raise RecipeError(
            f"{where}: expected exactly one of 'video' (a file) or 'synthetic' (a block), "
            f"got {'both' if has_video else 'neither'}"
        )
    synthetic = None
    if has_synth:
        try:
            synthetic = SynthSpec(**d["synthetic"])
        except ValueError as exc:
            raise RecipeError(f"{where}.synthetic: {exc}") from None
    for key in ("altitude", "view"):
        if key not in d and synthetic is None:
            raise RecipeError(f"{where}.{key}: required for a video flight")
    altitude = float(d.get("altitude", synthetic.altitude if synthetic else 0.0))
    view = d.get("view", synthetic.view if synthetic else "top-down")
    if synthetic is not None and ("altitude" in d or "view" in d):
        if altitude != synthetic.altitude or view != synthetic.view:
            raise RecipeError(
                f"{where}: altitude/view disagree with the synthetic block; "
                "expected them only in 'synthetic' or equal in both"
            )
    start, end = d.get("start"), d.get("end")
    if start is not None and end is not None and end <= start:
        raise RecipeError(f"{where}.end: expected end > start ({start}), got {end}")
    gcps, geo, distances = _gcps_from(d, where)
    georeference = None
    if "georeference" in d:
        g = d["georeference"]
        georeference = Georeference(orthophoto=base_dir / g["orthophoto"], min_inliers=int(g.get("min_inliers", 30)))
    if gcps or (synthetic is None and georeference is None):
        if len(gcps) < 4:
            raise RecipeError(
                f"{where}.gcps: expected at least 4 ground control points, got {len(gcps)}"
            )
        problems = gcp_geometry_problems([g.pixel for g in gcps], [g.world for g in gcps])
        if problems:
            field_, msg = problems[0]
            raise RecipeError(f"{where}.gcps{field_}: {msg}")
    max_rmse = d.get("calibration", {}).get("max_rmse_m")
    loc = d.get("location", {})
    if loc.get("date") is not None:
        _check_date(loc["date"], f"{where}.location.date")
    location = Location(
        id=None if loc.get("id") is None else str(loc["id"]),
        speed_limit_kmh=loc.get("speed_limit_kmh"),
        date=loc.get("date"),
        start_time=loc.get("start_time"),
    )
    roi = tuple((float(p[0]), float(p[1])) for p in d["roi"]) if "roi" in d else None
    lanes = _lanes_from(d["lanes"], where) if "lanes" in d else None
    lens = None
    if "camera" in d:
        c = d["camera"]
        try:
            lens = Lens.from_values(c["fx"], c["fy"], c["cx"], c["cy"], c.get("distortion") or [0.0] * 4)
        except ValueError as exc:
            raise RecipeError(f"{where}.camera.distortion: {exc}") from None
    settings = _detector_paths(_settings_from(d, defaults), base_dir, where)
    return Flight(
        id=d["id"],
        index=index,
        altitude=altitude,
        view=view,
        settings=_tracker_checked(settings, base_dir, where),
        video=(base_dir / d["video"]) if has_video else None,
        synthetic=synthetic,
        truth=(base_dir / d["truth"]) if "truth" in d else None,
        start=None if start is None else float(start),
        end=None if end is None else float(end),
        reference_frame=int(d.get("reference_frame", 0)),
        roi=roi,
        gcps=gcps,
        location=location,
        lanes=lanes,
        geo=geo,
        gcp_distances=distances,
        lens=lens,
        pitch=None if d.get("pitch") is None else float(d["pitch"]),
        tracks=tracks,
        frame_size=(int(d["frame_size"][0]), int(d["frame_size"][1])) if "frame_size" in d else None,
        fps=float(d["fps"]) if "fps" in d else None,
        gcp_fit=d.get("calibration", {}).get("fit", "least-squares"),
        gcp_ransac_m=float(d.get("calibration", {}).get("ransac_threshold_m", 1.0)),
        gcp_max_rmse_m=None if max_rmse is None else float(max_rmse),
        georeference=georeference,
    )


def _check_date(text: str, where: str) -> None:
    """Refuse a date of the right form that is not a day of the calendar (``2026-13-45``)."""
    try:
        datetime.date.fromisoformat(text)
    except ValueError:
        raise RecipeError(f"{where}: {text!r} is not a date of the calendar; expected yyyy-mm-dd, e.g. 2026-05-14") from None


def _points(raw: Any) -> tuple[tuple[float, float], ...]:
    return tuple((float(p[0]), float(p[1])) for p in raw)


def _lanes_from(d: Mapping[str, Any], where: str) -> LaneSpec:
    has_c, has_m = "centerlines" in d, "markings" in d
    if has_c == has_m:
        raise RecipeError(
            f"{where}.lanes: expected exactly one of 'centerlines' or 'markings', got {'both' if has_c else 'neither'}"
        )
    centerlines = tuple(
        (None if c.get("id") is None else int(c["id"]), _points(c["points"]), float(c.get("width", 3.5)))
        for c in d.get("centerlines", [])
    )
    ids = [c[0] for c in centerlines if c[0] is not None]
    if len(set(ids)) != len(ids):
        raise RecipeError(f"{where}.lanes.centerlines: lane ids must be unique, got {ids}")
    if ids and len(ids) != len(centerlines):
        raise RecipeError(f"{where}.lanes.centerlines: give an id to every lane or to none")
    markings = tuple(tuple(_points(line) for line in cw) for cw in d.get("markings", []))
    return LaneSpec(
        space=d.get("space", "ground"),
        centerlines=centerlines,
        markings=markings,
        hysteresis_m=float(d.get("hysteresis_m", 0.3)),
        hysteresis_s=float(d.get("hysteresis_s", 0.5)),
    )


def _gcps_from(
    d: Mapping[str, Any], where: str
) -> tuple[tuple[GCP, ...], GeoFrame | None, tuple[tuple[str, str, float, float], ...]]:
    """GCPs in local metres, from any of the three forms a recipe may use.

    Returns the GCPs, the geo frame (latitude/longitude GCPs) and the
    measured distances with their residuals (distance GCPs).
    """
    raw = list(d.get("gcps", []))
    forms = []
    for k, g in enumerate(raw):
        has_w, has_lat, has_lon = "world" in g, "lat" in g, "lon" in g
        if has_lat != has_lon:
            raise RecipeError(f"{where}.gcps[{k}]: expected both lat and lon, got only {'lat' if has_lat else 'lon'}")
        if has_w and has_lat:
            raise RecipeError(f"{where}.gcps[{k}]: expected either world or lat/lon, got both")
        forms.append("world" if has_w else "geo" if has_lat else "distances")
    if len(set(forms)) > 1:
        k = next(i for i, f in enumerate(forms) if f != forms[0])
        raise RecipeError(
            f"{where}.gcps[{k}]: gives {_FORM_TEXT[forms[k]]} but gcps[0] gives {_FORM_TEXT[forms[0]]}; "
            "expected every GCP of a flight in the same form"
        )
    form = forms[0] if forms else "world"
    if "gcp_distances" in d and form != "distances":
        raise RecipeError(
            f"{where}.gcp_distances: only used with GCPs that give neither world nor lat/lon"
        )
    ids = [None if g.get("id") is None else str(g["id"]) for g in raw]
    pixels = np.array([[float(g["pixel"][0]), float(g["pixel"][1])] for g in raw]).reshape(-1, 2)
    geo = None
    distances: tuple[tuple[str, str, float, float], ...] = ()
    lat = lon = [None] * len(raw)
    if form == "world":
        world = np.array([[float(g["world"][0]), float(g["world"][1])] for g in raw]).reshape(-1, 2)
    elif form == "geo":
        lat = [float(g["lat"]) for g in raw]
        lon = [float(g["lon"]) for g in raw]
        geo = GeoFrame.around(lat, lon)
        world = geo.to_local(lat, lon)
        if len(raw) >= 3 and mirrored(pixels, world):
            raise RecipeError(
                f"{where}.gcps: latitude and longitude look swapped: the GCPs' positions are a mirror "
                f"image of their pixels{_swap_residuals(pixels, lat, lon)}; expected lat (north) "
                "and lon (east) in WGS84 degrees"
            )
    else:
        if "gcp_distances" not in d:
            raise RecipeError(
                f"{where}.gcps[0]: expected world: [x, y] or lat/lon, or gcp_distances between the GCPs"
            )
        missing = [k for k, i in enumerate(ids) if i is None]
        if missing:
            raise RecipeError(f"{where}.gcps[{missing[0]}].id: GCPs located by distances need an id")
        if len(raw) < 4:
            raise RecipeError(f"{where}.gcps: expected at least 4 ground control points, got {len(raw)}")
        pairs = [(str(m["between"][0]), str(m["between"][1]), float(m["m"])) for m in d["gcp_distances"]]
        try:
            world, res = layout_from_distances(ids, pixels, pairs, where)
        except CalibrationError as exc:
            raise RecipeError(str(exc)) from None
        distances = tuple((a, b, m, float(r)) for (a, b, m), r in zip(pairs, res, strict=True))
    gcps = tuple(
        GCP(
            pixel=(float(pixels[k, 0]), float(pixels[k, 1])),
            world=(float(world[k, 0]), float(world[k, 1])),
            id=ids[k],
            lat=lat[k],
            lon=lon[k],
        )
        for k in range(len(raw))
    )
    return gcps, geo, distances


_FORM_TEXT = {"world": "world metres", "geo": "lat/lon", "distances": "only a pixel"}


def _swap_residuals(pixels: np.ndarray, lat: list[float], lon: list[float]) -> str:
    """Residual RMS as given and with lat/lon swapped, when there are enough points to tell."""
    if len(pixels) < 5:
        return ""
    from dtdata.geometry.calibrate import fit_homography

    try:
        given = fit_homography(pixels, GeoFrame.around(lat, lon).to_local(lat, lon)).rmse_m
        swapped = fit_homography(pixels, GeoFrame.around(lon, lat).to_local(lon, lat)).rmse_m
    except CalibrationError:
        return ""
    return f" (residual RMS {given:.2f} m as given, {swapped:.2f} m with lat and lon swapped)"


def _tracker_checked(settings: Settings, base_dir: Path, where: str) -> Settings:
    """Check the tracker name against the registry; resolve ``reid_model`` against the recipe folder."""
    from dtdata.registry import available

    tr = settings.tracker
    names = available("tracker")
    if tr.name not in names:
        raise RecipeError(f"{where}.tracker.name: unknown tracker {tr.name!r}; available: {', '.join(names)}")
    if tr.reid_model is not None and not Path(tr.reid_model).is_absolute():
        tr = dataclasses.replace(tr, reid_model=str(base_dir / tr.reid_model))
        settings = dataclasses.replace(settings, tracker=tr)
    return settings


def _detector_paths(settings: Settings, base_dir: Path, where: str) -> Settings:
    """Check what each detector needs and resolve its files against the recipe folder."""
    d = settings.detector
    changes: dict[str, Any] = {}
    if d.name == "onnx":
        if not d.model:
            raise RecipeError(f"{where}.detector.model: required for the onnx detector (an .onnx file)")
        changes["model"] = str(base_dir / d.model)
    if d.name == "learned" and d.model:
        changes["model"] = str(base_dir / d.model)
    if d.name == "file":
        for key in ("path", "format"):
            if not getattr(d, key):
                raise RecipeError(f"{where}.detector.{key}: required for the file detector (imported detections)")
        changes["path"] = str(base_dir / d.path)
    if d.class_names is not None and not isinstance(d.class_names, tuple):
        changes["class_names"] = tuple(d.class_names)
    if not changes:
        return settings
    return dataclasses.replace(settings, detector=dataclasses.replace(d, **changes))


def _sha256(raw: bytes) -> str:
    return hashlib.sha256(raw).hexdigest()
