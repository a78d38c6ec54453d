"""Stabilisation: registration to the reference against the true camera motion."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import dtdata
from dtdata.errors import InputError
from dtdata.synth import SynthResult, SynthSpec, render_flight
from dtdata.synth.encode import VideoWriter
from dtdata.synth.registration import registration_error_px, true_frame_homographies
from dtdata.video.decode import iter_frames
from dtdata.video.stabilize import Registrar, RegistrationLimits, transforms_table
from tests.conftest import square_gcps, write_recipe

DRIFT = SynthSpec(seconds=6.0, fps=10, resolution=(480, 270), seed=2, jitter=10.0, altitude=30.0)


@pytest.fixture(scope="module")
def drifting(tmp_path_factory: pytest.TempPathFactory) -> SynthResult:
    """A flight whose camera wanders far (jitter 10): the view moves by about a tenth of the frame."""
    return render_flight(DRIFT, tmp_path_factory.mktemp("drift"))


def _register_all(res: SynthResult, limits: RegistrationLimits | None = None) -> tuple[list, Registrar]:
    frames = iter_frames(res.video, 0, res.num_frames)
    _, ref = next(iter_frames(res.video, 0, 1))
    reg = Registrar(ref, limits=limits)
    return [reg.register(img, i) for i, img in frames], reg


@pytest.fixture(scope="module")
def registered(drifting: SynthResult) -> tuple[list, Registrar]:
    return _register_all(drifting)


def test_registration_error_is_far_below_a_pixel(registered: tuple[list, Registrar]) -> None:
    truth = true_frame_homographies(DRIFT)
    moved = max(registration_error_px(np.eye(3), H, DRIFT.resolution) for H in truth)
    assert moved > 20  # the camera really moves
    transforms, _ = registered
    errors = [registration_error_px(t.H, truth[t.frame], DRIFT.resolution) for t in transforms]
    assert all(t.ok for t in transforms)
    assert np.median(errors) < 0.2 and max(errors) < 0.5, errors
    # Quality is reported per frame.
    assert all(t.inliers >= 12 and t.error_px < 0.5 and 0 < t.coverage <= 1 for t in transforms)


def test_far_moves_use_a_keyframe_tied_to_the_reference(drifting: SynthResult) -> None:
    # A keyframe as soon as a frame's inliers span less than 90 % of the reference's.
    transforms, _ = _register_all(drifting, RegistrationLimits(keyframe_coverage=0.9))
    anchors = {t.anchor for t in transforms}
    assert 0 in anchors and len(anchors) >= 2, anchors
    truth = true_frame_homographies(DRIFT)
    late = [registration_error_px(t.H, truth[t.frame], DRIFT.resolution) for t in transforms if t.anchor != 0]
    assert np.median(late) < 0.3


def test_features_avoid_vehicles_that_move(drifting: SynthResult, registered: tuple[list, Registrar]) -> None:
    truth = pd.read_parquet(drifting.truth)
    boxes = truth[(truth.frame == 0)][["bboxLeft", "bboxTop", "bboxWidth", "bboxHeight"]].to_numpy()
    assert len(boxes) > 0

    def on_vehicles(reg: Registrar) -> int:
        pts = reg._ref.pts / reg.scale
        x, y = pts[:, 0:1], pts[:, 1:2]
        b = boxes
        inside = (x >= b[:, 0]) & (x <= b[:, 0] + b[:, 2]) & (y >= b[:, 1]) & (y <= b[:, 1] + b[:, 3])
        return int(inside.any(axis=1).sum())

    _, ref = next(iter_frames(drifting.video, 0, 1))
    before = on_vehicles(Registrar(ref))
    _, reg = registered
    assert before >= 20
    assert on_vehicles(reg) <= 0.2 * before  # the rest sit at box edges cut by the frame border
    # Boxes known up front (e.g. detections of the reference frame) are left out from the start.
    assert on_vehicles(Registrar(ref, exclude_boxes=np.c_[boxes[:, :2], boxes[:, :2] + boxes[:, 2:]])) == 0


def test_a_frame_that_cannot_be_registered_is_flagged(drifting: SynthResult) -> None:
    frames = list(iter_frames(drifting.video, 0, 12))
    reg = Registrar(frames[0][1])
    rng = np.random.default_rng(0)
    out = []
    for i, img in frames:
        if i == 5:
            img = rng.integers(0, 255, img.shape, dtype=np.uint8)
        out.append(reg.register(img, i))
    bad = [t.frame for t in out if not t.ok]
    assert bad == [5]
    np.testing.assert_allclose(out[5].H, out[4].H)  # the last good transform, flagged
    table = pd.DataFrame(transforms_table(out, 10.0))
    assert table.registrationDegraded.tolist() == [i == 5 for i in range(12)]
    assert np.isnan(table.errorPx[5]) or table.errorPx[5] > 1.5


def test_build_stops_when_most_frames_fail(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    with VideoWriter(tmp_path / "noise.mp4", (640, 360), 10.0, 18) as w:
        for _ in range(12):
            w.write(rng.integers(0, 255, (360, 640, 3), dtype=np.uint8))
    gcps = [{"pixel": [g["pixel"][0] / 2, g["pixel"][1] / 2], "world": g["world"]} for g in square_gcps()]
    recipe = write_recipe(
        tmp_path,
        {"dataset": {"name": "n"}, "flights": [{"id": "noisy", "video": "noise.mp4", "altitude": 50, "view": "top-down", "gcps": gcps}]},
    )
    with pytest.raises(InputError, match=r"flights\[0\] \(noisy\): 11 of 12 frames .* cannot be registered"):
        dtdata.build(recipe)
    assert not (tmp_path / "build" / "noisy").exists()
