"""SynthSpec: defaults a user relies on, and errors that name the bad field."""

from __future__ import annotations

import pytest

from dtdata.synth import SynthSpec


def test_defaults_fill_in_pitch_frames_and_name() -> None:
    spec = SynthSpec()
    assert spec.camera_pitch == 90.0
    assert SynthSpec(view="oblique").camera_pitch == 50.0
    assert SynthSpec(view="oblique", pitch=65).camera_pitch == 65.0
    assert spec.num_frames == 300
    assert spec.default_dataset_name() == "synth-50m-top-down-moderate-s0"


def test_resolution_accepts_list_and_string() -> None:
    assert SynthSpec(resolution=[640, 360]).resolution == (640, 360)
    assert SynthSpec(resolution="1920x1080").resolution == (1920, 1080)


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("altitude", 29.9),
        ("altitude", 81),
        ("altitude", "50"),
        ("view", "side"),
        ("pitch", 39.0),
        ("pitch", 91.0),
        ("seconds", 0.0),
        ("seconds", float("nan")),
        ("fps", 0.0),
        ("resolution", (641, 360)),
        ("resolution", (3842, 2160)),
        ("resolution", (640,)),
        ("density", "heavy"),
        ("lanes_per_direction", 1),
        ("lanes_per_direction", 5),
        ("lanes_per_direction", 3.0),
        ("seed", -1),
        ("seed", True),
        ("jitter", -0.1),
        ("noise", -1.0),
        ("gcp_noise_px", -0.5),
        ("crf", 52),
    ],
)
def test_bad_field_raises_value_error_naming_it(field: str, value: object) -> None:
    with pytest.raises(ValueError, match=rf"SynthSpec\.{field} must"):
        SynthSpec(**{field: value})


def test_too_short_clip_is_refused() -> None:
    with pytest.raises(ValueError, match="seconds"):
        SynthSpec(seconds=0.01, fps=30)
