"""Parameters of a synthetic drone flight, checked when they are made."""

from __future__ import annotations

import math
import re
from dataclasses import asdict, dataclass
from typing import Any

VIEWS = ("top-down", "oblique")
ROADS = ("straight", "curved")
RADIUS_RANGE = (100.0, 3000.0)
"""Radius of a curved road's centre line, metres."""
DENSITY_PER_KM = {"light": 6.0, "moderate": 15.0, "dense": 30.0}
"""Target vehicles per km and lane for each density name."""
MAX_RESOLUTION = (3840, 2160)
MIN_SIDE_PX = 64
DEFAULT_PITCH = {"top-down": 90.0, "oblique": 50.0}


class SpecError(ValueError):
    """A field of :class:`SynthSpec` out of its range.

    ``str()`` reads ``SynthSpec.<field> must be ...``; :attr:`field` and
    :attr:`reason` (``must be ..., got ...``) let a caller name the field in
    its own terms (a command-line option, a recipe path).
    """

    def __init__(self, field: str, reason: str) -> None:
        super().__init__(f"SynthSpec.{field} {reason}")
        self.field = field
        self.reason = reason


def _number(name: str, value: Any, lo: float, hi: float, lo_open: bool = False) -> float:
    """Check that ``value`` is a real number in the range and return it as float."""
    lo_text = f"({lo:g}" if lo_open else f"[{lo:g}"
    expected = f"must be a number in {lo_text}, {hi:g}]"
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise SpecError(name, f"{expected}, got {value!r}")
    v = float(value)
    if not math.isfinite(v) or v > hi or v < lo or (lo_open and v == lo):
        raise SpecError(name, f"{expected}, got {value!r}")
    return v


def _integer(name: str, value: Any, lo: int, hi: int | None) -> int:
    """Check that ``value`` is an integer in the range and return it."""
    hi_text = "" if hi is None else f"{hi}"
    expected = f"must be an integer in [{lo}, {hi_text or 'inf'}]"
    if isinstance(value, bool) or not isinstance(value, int):
        raise SpecError(name, f"{expected}, got {value!r}")
    if value < lo or (hi is not None and value > hi):
        raise SpecError(name, f"{expected}, got {value!r}")
    return int(value)


def _choice(name: str, value: Any, choices: tuple[str, ...]) -> str:
    if value not in choices:
        names = ", ".join(repr(c) for c in choices)
        raise SpecError(name, f"must be one of {names}, got {value!r}")
    return str(value)


def _resolution(value: Any) -> tuple[int, int]:
    expected = (
        f"must be (width, height) with even integers from {MIN_SIDE_PX} "
        f"up to {MAX_RESOLUTION[0]}x{MAX_RESOLUTION[1]}"
    )
    if isinstance(value, str) and re.fullmatch(r"\s*\d+\s*[xX]\s*\d+\s*", value):
        value = tuple(int(p) for p in value.lower().split("x"))
    try:
        w, h = value
    except (TypeError, ValueError):
        raise SpecError("resolution", f"{expected}, got {value!r}") from None
    for side, hi in ((w, MAX_RESOLUTION[0]), (h, MAX_RESOLUTION[1])):
        if isinstance(side, bool) or not isinstance(side, int):
            raise SpecError("resolution", f"{expected}, got {value!r}")
        if side < MIN_SIDE_PX or side > hi or side % 2:
            raise SpecError("resolution", f"{expected}, got {value!r}")
    return int(w), int(h)


def _radius(road: str, value: Any) -> float | None:
    lo, hi = RADIUS_RANGE
    if road == "straight":
        if value is not None:
            reason = f"must be None for a straight road (give road='curved'), got {value!r}"
            raise SpecError("radius", reason)
        return None
    if value is None:
        reason = f"must be given for a curved road: a number in [{lo:g}, {hi:g}] m, got None"
        raise SpecError("radius", reason)
    return _number("radius", value, lo, hi)


def _red_light(value: Any) -> tuple[float, float] | None:
    if value is None:
        return None
    expected = "must be None or (start, end) seconds with 0 <= start < end"
    try:
        start, end = value
        start, end = _number("red_light", start, 0.0, 600.0), _number("red_light", end, 0.0, 600.0)
    except (TypeError, ValueError):
        raise SpecError("red_light", f"{expected}, got {value!r}") from None
    if end <= start:
        raise SpecError("red_light", f"{expected}, got {value!r}")
    return start, end


@dataclass(frozen=True)
class SynthSpec:
    """What to render: camera, clip, road, traffic, noise and encoding.

    Every field is checked on construction; a bad value raises
    :class:`SpecError` (a ``ValueError``) whose message names the field and
    the expected range.

    Attributes:
        altitude: Camera height above the road in metres, 30 to 80.
        view: ``"top-down"`` or ``"oblique"``.
        pitch: Degrees below the horizon, 40 to 90 (90 looks straight down);
            ``None`` gives 90 for top-down and 50 for oblique.
        seconds: Clip length in seconds, more than 0 and at most 600.
        fps: Frames per second, 1 to 120.
        resolution: ``(width, height)`` in pixels, even, up to 3840x2160
            (a ``"1280x720"`` string is accepted too).
        density: ``"light"``, ``"moderate"`` or ``"dense"`` (about 6, 15 or 30
            vehicles per km and lane).
        lanes_per_direction: Lanes each way, 2 to 4.
        seed: Non-negative random seed; the same spec gives the same flight.
        jitter: Scale of camera jitter and slow drift, 0 (still) to 10.
        noise: Sensor noise standard deviation in 8-bit grey levels, 0 to 50.
        gcp_noise_px: Standard deviation of Gaussian noise on the GCP pixel
            coordinates written to the recipe, 0 to 20.
        crf: x264 constant rate factor, 0 (lossless) to 51.
        red_light: ``(start, end)`` in seconds of the clip during which a
            traffic light in the middle of the view is red for traffic
            towards +x: vehicles queue at its stop line and drive off when it
            turns green (stop-and-go). ``None`` (default): no light.
            On a curved road the light stands at the middle of the view
            along the road and holds traffic towards +s.
        road: ``"straight"`` (along x) or ``"curved"``: a road whose
            centre line leaves the origin heading +x and turns left (towards
            +y) on a circle of ``radius`` (:mod:`dtdata.synth.shape`).
        radius: Radius of the curved road's centre line in metres, 100 to
            3000; required for a curved road, ``None`` for a straight one.

    Example:
        >>> spec = SynthSpec(view="oblique", seconds=2.0, resolution=(640, 360))
        >>> spec.camera_pitch, spec.num_frames
        (50.0, 60)
    """

    altitude: float = 50.0
    view: str = "top-down"
    pitch: float | None = None
    seconds: float = 10.0
    fps: float = 30.0
    resolution: tuple[int, int] = (1280, 720)
    density: str = "moderate"
    lanes_per_direction: int = 3
    seed: int = 0
    jitter: float = 1.0
    noise: float = 2.0
    gcp_noise_px: float = 0.0
    crf: int = 18
    red_light: tuple[float, float] | None = None
    road: str = "straight"
    radius: float | None = None

    def __post_init__(self) -> None:
        checked: dict[str, Any] = {
            "altitude": _number("altitude", self.altitude, 30.0, 80.0),
            "view": _choice("view", self.view, VIEWS),
            "pitch": None if self.pitch is None else _number("pitch", self.pitch, 40.0, 90.0),
            "seconds": _number("seconds", self.seconds, 0.0, 600.0, lo_open=True),
            "fps": _number("fps", self.fps, 1.0, 120.0),
            "resolution": _resolution(self.resolution),
            "density": _choice("density", self.density, tuple(DENSITY_PER_KM)),
            "lanes_per_direction": _integer("lanes_per_direction", self.lanes_per_direction, 2, 4),
            "seed": _integer("seed", self.seed, 0, None),
            "jitter": _number("jitter", self.jitter, 0.0, 10.0),
            "noise": _number("noise", self.noise, 0.0, 50.0),
            "gcp_noise_px": _number("gcp_noise_px", self.gcp_noise_px, 0.0, 20.0),
            "crf": _integer("crf", self.crf, 0, 51),
            "red_light": _red_light(self.red_light),
            "road": _choice("road", self.road, ROADS),
        }
        checked["radius"] = _radius(checked["road"], self.radius)
        if round(checked["seconds"] * checked["fps"]) < 1:
            raise SpecError(
                "seconds", f"must give at least one frame at {checked['fps']:g} fps, got {self.seconds!r}"
            )
        for name, value in checked.items():
            object.__setattr__(self, name, value)

    @property
    def camera_pitch(self) -> float:
        """The pitch in degrees below the horizon, with the view's default filled in."""
        return DEFAULT_PITCH[self.view] if self.pitch is None else float(self.pitch)

    @property
    def num_frames(self) -> int:
        """Number of frames in the clip: ``round(seconds * fps)``."""
        return int(round(self.seconds * self.fps))

    @property
    def density_per_km(self) -> float:
        """Target vehicles per km and lane."""
        return DENSITY_PER_KM[self.density]

    def default_dataset_name(self) -> str:
        """The dataset name used when none is given, e.g. ``synth-50m-top-down-moderate-s0``
        (``synth-50m-top-down-moderate-r500-s0`` on a curved road of radius 500 m)."""
        curve = "" if self.radius is None else f"r{self.radius:g}-"
        return f"synth-{self.altitude:g}m-{self.view}-{self.density}-{curve}s{self.seed}"

    def to_dict(self) -> dict[str, Any]:
        """The fields as plain JSON-able values (resolution as a list).

        ``red_light`` is left out when there is no light, and ``road`` and
        ``radius`` for a straight road, so such specs keep their hashes.
        """
        d = asdict(self)
        d["resolution"] = list(self.resolution)
        if self.road == "straight":
            del d["road"], d["radius"]
        if self.red_light is None:
            del d["red_light"]  # keeps hashes of specs without a light unchanged
        else:
            d["red_light"] = list(self.red_light)
        return d
