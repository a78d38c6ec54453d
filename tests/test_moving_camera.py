"""A flight that is not hovering: the reference leaves the view, or one plane no longer explains the motion."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

import dtdata
from dtdata.errors import InputError
from dtdata.synth import SynthSpec, render_flight
from dtdata.synth.encode import VideoWriter
from dtdata.video.decode import iter_frames
from dtdata.video.stabilize import Registrar, view_share
from tests.conftest import write_recipe

SIZE = (320, 180)
FPS = 10.0
# A wide top-down view with traffic; the test clips are 320x180 windows cut out of its middle rows.
STRIP = SynthSpec(seconds=2.0, fps=10, resolution=(960, 540), seed=4, jitter=0.0, altitude=30.0, density="moderate")
GCPS = [
    {"pixel": [u, v], "world": [u / 10.0, -v / 10.0]} for u, v in [(40, 30), (280, 30), (280, 150), (40, 150), (160, 90)]
]


@pytest.fixture(scope="module")
def strip(tmp_path_factory: pytest.TempPathFactory) -> list[np.ndarray]:
    res = render_flight(STRIP, tmp_path_factory.mktemp("strip"))
    return [img for _, img in iter_frames(res.video, 0, res.num_frames)]


def travelling(strip: list[np.ndarray], px_per_frame: float, parallax: tuple[float, ...] = ()) -> list[np.ndarray]:
    """A camera flying right over the strip at ``px_per_frame``: frame k is the window at ``k * px_per_frame``.

    With ``parallax``, textured blocks (roofs of buildings of several heights)
    stand above the road, block ``i`` moving ``1 + parallax[i % len(parallax)]``
    times as fast as the road: no single plane explains the whole view.
    """
    rng = np.random.default_rng(7)
    w, h = SIZE
    roofs = [
        (x + 35 * (r % 2), y, rng.integers(40, 255, (44, 52, 3), dtype=np.uint8))
        for r, y in enumerate((4, 64, 124))
        for x in range(0, 2000, 70)
    ]
    out = []
    for k, img in enumerate(strip):
        x0 = int(round(k * px_per_frame))
        frame = img[180:360, x0:x0 + w].copy()
        for i, (x, y, tex) in enumerate(roofs if parallax else []):
            u = x - int(round(k * px_per_frame * parallax[i % len(parallax)]))
            a, b = max(u, 0), min(u + tex.shape[1], w)
            if a < b:
                frame[y:y + tex.shape[0], a:b] = tex[:, a - u:b - u]
        out.append(frame)
    return out


def write_video(path: Path, frames: list[np.ndarray]) -> Path:
    with VideoWriter(path, SIZE, FPS, 16) as vw:
        for f in frames:
            vw.write(f)
    return path


def register(frames: list[np.ndarray]) -> tuple[list, Registrar]:
    reg = Registrar(frames[0])
    return [reg.register(f, i) for i, f in enumerate(frames)], reg


def test_view_share_is_the_part_of_the_reference_still_in_view() -> None:
    shift = np.array([[1.0, 0, 80], [0, 1, 0], [0, 0, 1]])  # the view moved a quarter frame right
    assert view_share(np.eye(3), SIZE) == 1.0
    assert view_share(shift, SIZE) == pytest.approx(0.75, abs=0.02)
    left_half = np.zeros(SIZE[::-1], np.uint8)
    left_half[:, :160] = 255
    assert view_share(shift, SIZE, left_half) == pytest.approx(0.5, abs=0.03)  # of a region of interest
    # A reference point past the horizon of the frame (behind its camera) is not in view.
    tilted = np.array([[1.0, 0, 0], [0, 1, 0], [0, 0.01, 1]])  # reference rows below 100 lie past it
    assert view_share(tilted, SIZE) < 1.0


def test_a_hovering_flight_with_strong_drift_is_not_flagged(tmp_path: Path) -> None:
    spec = SynthSpec(seconds=3.0, fps=10, resolution=SIZE, seed=5, jitter=10.0, altitude=30.0, density="dense")
    res = render_flight(spec, tmp_path)
    transforms, reg = register([img for _, img in iter_frames(res.video, 0, res.num_frames)])
    # Neither travel check fires (a frame whose registration fails for want of features, in
    # dense traffic, is flagged as before: its share is not what this test is about, and it
    # varies with the encoder's threads from one render to the next).
    assert reg.left_view is None and reg.plane_lost is None
    assert sum(not t.ok for t in transforms) <= 0.1 * len(transforms), [t for t in transforms if not t.ok]


def test_frames_that_show_less_than_half_of_the_reference_are_flagged(strip: list[np.ndarray]) -> None:
    transforms, reg = register(travelling(strip, 12.0))
    # 12 px a frame: frame 14 is 168 px on, more than half of the 320 px view.
    assert reg.left_view is not None and reg.left_view[0] == 14
    assert reg.left_view[1] == pytest.approx(1 - 168 / 320, abs=0.03)
    assert [t.frame for t in transforms if not t.ok] == list(range(14, 20))
    # Flagged frames keep their own transform (the registration itself is fine): x + 12 k.
    for t in transforms[12:]:
        assert t.anchor >= 0
        np.testing.assert_allclose(t.H @ [10.0, 90.0, 1.0], [10.0 + 12 * t.frame, 90.0, 1.0], atol=0.5)


def test_parallax_flags_the_frames_from_where_one_plane_no_longer_explains_the_motion(strip: list[np.ndarray]) -> None:
    still, _ = register(travelling(strip, 0.0, (0.3, 0.6, 1.0)))  # roofs, but a camera that hovers
    assert all(t.ok for t in still)
    transforms, reg = register(travelling(strip, 3.0, (0.3, 0.6, 1.0)))
    assert reg.left_view is None  # the reference is still mostly in view ...
    assert reg.plane_lost == 10  # ... but the roofs move against the road (the first 10 frames are measured)
    assert [t.frame for t in transforms if not t.ok] == list(range(10, 20))


def _build(tmp_path: Path, frames: list[np.ndarray]) -> Path:
    """A recipe for the clip, with one vehicle's track (MOTChallenge, frame pixels) imported."""
    write_video(tmp_path / "clip.mp4", frames)
    rows = [f"{k + 1},1,{100 - 2 * k},80,44,20,1,1,1" for k in range(len(frames))]
    (tmp_path / "gt.txt").write_text("\n".join(rows) + "\n")
    flight = {
        "id": "fly", "video": "clip.mp4", "altitude": 30, "view": "top-down", "gcps": GCPS,
        "tracks": {"path": "gt.txt", "format": "mot"},
    }
    return write_recipe(tmp_path, {"dataset": {"name": "moving", "output": "build"}, "flights": [flight]})


def test_a_build_flags_the_rows_after_the_reference_left_the_view_and_warns(
    strip: list[np.ndarray], tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    recipe = _build(tmp_path, travelling(strip, 12.0))
    with caplog.at_level(logging.WARNING):
        dtdata.build(recipe)
    shown = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    assert any(
        "fly: from frame 14 on, only 4" in m and "of the reference frame 0 is still in view" in m and "6 of 20 frames" in m
        for m in shown
    ), shown
    rec = tmp_path / "build" / "fly"
    frames = pd.read_parquet(rec / "frames.parquet")
    assert frames.registrationDegraded.tolist() == [f >= 14 for f in range(20)]
    tracks = pd.read_parquet(rec / "tracks.parquet")
    assert len(tracks) == 20 and (tracks.registrationDegraded == (tracks.frame >= 14)).all()
    assert pd.read_parquet(rec / "recordingMeta.parquet").numDegradedFrames.iloc[0] == 6


def test_a_build_refuses_a_flight_that_mostly_travels(strip: list[np.ndarray], tmp_path: Path) -> None:
    recipe = _build(tmp_path, travelling(strip, 24.0))
    with pytest.raises(InputError, match=(
        r"flights\[0\] \(fly\): .*clip\.mp4 is not a hovering flight: from frame 7 on, only 4\d% of the "
        r"reference frame 0 is still in view .* 13 of 20 frames are flagged, expected at most 50%\. "
        r"Build the hovering part with flights\[0\]\.end: 0\.70"
    )):
        dtdata.build(recipe)
    assert not (tmp_path / "build" / "fly").exists()


def test_with_a_region_of_interest_its_share_in_view_counts(strip: list[np.ndarray], tmp_path: Path) -> None:
    # The left 200 px of the reference are the road of interest: at 12 px a frame, half of it has left by frame 9.
    recipe = _build(tmp_path, travelling(strip, 12.0))
    data = yaml.safe_load(recipe.read_text())
    data["flights"][0]["roi"] = [[0, 0], [200, 0], [200, 180], [0, 180]]
    recipe.write_text(yaml.safe_dump(data))
    with pytest.raises(InputError, match=(
        r"from frame 9 on, only 4\d% of the region of interest in reference frame 0 is still in view"
    )):
        dtdata.build(recipe)
