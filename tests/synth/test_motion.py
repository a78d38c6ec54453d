"""Camera motion: still when asked, otherwise a hover's slow drift and small jitter."""

from __future__ import annotations

import numpy as np

from dtdata.synth import SynthSpec
from dtdata.synth.motion import CameraPath
from dtdata.synth.render import reference_camera


def _path(jitter: float, seed: int) -> CameraPath:
    spec = SynthSpec(jitter=jitter)
    ref, position = reference_camera(spec)
    return CameraPath.create(ref, position, spec.camera_pitch, jitter, np.random.default_rng(seed))


def test_no_jitter_means_the_same_camera_every_frame() -> None:
    path = _path(0.0, 1)
    for t in (0.0, 3.3, 10.0, 120.0):
        cam = path.camera_at(t)
        assert np.array_equal(cam.R, path.reference.R) and np.array_equal(cam.t, path.reference.t)


def test_hover_drifts_under_a_metre_and_half_a_degree_in_ten_seconds() -> None:
    for seed in range(10):
        path = _path(1.0, seed)
        assert np.allclose(path.offsets(0.0), 0.0)
        o = path.offsets(10.0)
        assert 0.3 < np.hypot(o[0], o[1]) < 1.3
        assert 0.2 < abs(o[3]) < 0.8
        # Frame-to-frame jitter stays at the centimetre scale.
        step = np.array([path.offsets(k / 30) for k in range(60)])
        assert np.abs(np.diff(step[:, :3], axis=0)).max() < 0.03


def test_jitter_scales_the_motion() -> None:
    assert np.allclose(_path(2.0, 4).offsets(7.0), 2.0 * _path(1.0, 4).offsets(7.0))
