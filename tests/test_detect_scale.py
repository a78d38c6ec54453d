"""The built-in detector at a processing scale, reduced decoding and decoding ahead."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from dtdata.detect.metrics import FrameBoxes, evaluate_detections
from dtdata.errors import RecipeError
from dtdata.geometry.calibrate import fit_homography
from dtdata.recipe import Flight, load_recipe
from dtdata.stages.detection import (
    AUTO_CAR_PX,
    coarsest_metres_per_px,
    detection_scale,
    iter_detections,
)
from dtdata.stages.frames import background_samples, register_frames
from dtdata.synth import SynthSpec, render_flight
from dtdata.synth.registration import registration_error_px, true_frame_homographies
from dtdata.video.background import modal_background
from dtdata.video.decode import (
    View,
    iter_frame_views,
    iter_frames,
    iter_sparse_frames,
    prefetch,
    probe,
)
from dtdata.video.stabilize import Registrar
from dtdata.video.warp import box_to_frame

SPEC = SynthSpec(altitude=30, seconds=3, fps=10, resolution=(1280, 720), seed=7, jitter=3.0)


@pytest.fixture(scope="module")
def flight_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """30 m top-down, 1280x720 (cars about 125 px long), 3 s at 10 fps, a wandering camera."""
    out = tmp_path_factory.mktemp("scale")
    render_flight(SPEC, out)
    return out


def _flight(folder: Path, **detector: object) -> Flight:
    detector.setdefault("scale", "auto")
    flight = load_recipe(folder / "recipe.yaml").flights[0]
    det = dataclasses.replace(flight.settings.detector, **detector)
    return dataclasses.replace(flight, settings=dataclasses.replace(flight.settings, detector=det))


def _score(folder: Path, flight: Flight) -> tuple[float, float, list[np.ndarray], tuple[int, ...]]:
    """(precision, recall, boxes per frame, background shape) of the built-in detector on the flight."""
    info = probe(flight.video)
    cal = fit_homography([g.pixel for g in flight.gcps], [g.world for g in flight.gcps])
    transforms, samples, valid = register_frames(flight, flight.video, info, 0, info.num_frames, lambda *a: None, cal)
    bg = modal_background(samples, valid=valid)
    truth = pd.read_parquet(folder / "truth.parquet")
    by_frame = dict(tuple(truth.groupby("frame")))
    frames, all_boxes = [], []
    for i, d in iter_detections(flight, flight.video, info, transforms, bg, None, 0, cal):
        boxes = np.array([box_to_frame(b, transforms[i].H) for b in d.boxes]).reshape(-1, 4)
        all_boxes.append(d.boxes)
        g = by_frame[i]
        gt = np.stack([g.bboxLeft, g.bboxTop, g.bboxLeft + g.bboxWidth, g.bboxTop + g.bboxHeight], 1)
        lab = np.full(len(boxes), "vehicle", object)
        frames.append(FrameBoxes(boxes, d.scores, lab, gt, np.full(len(gt), "vehicle", object), g.visibility < 0.9))
    r = evaluate_detections(frames, class_aware=False)["all"]
    return r.precision, r.recall, all_boxes, bg.shape


def test_auto_scale_finds_the_same_vehicles_in_full_resolution_pixels(flight_dir: Path) -> None:
    p1, r1, boxes1, shape1 = _score(flight_dir, _flight(flight_dir, scale=1.0))
    p2, r2, boxes2, shape2 = _score(flight_dir, _flight(flight_dir))  # auto: 0.625
    assert shape1 == (720, 1280, 3) and shape2 == (450, 800, 3)
    assert r1 > 0.9 and p1 > 0.9
    assert r2 >= r1 - 0.03 and p2 >= p1 - 0.03, (p1, r1, p2, r2)
    # Boxes come back in full-resolution reference pixels, within a few pixels of the full-scale ones.
    b1, b2 = np.concatenate(boxes1), np.concatenate(boxes2)
    c1, c2 = (b1[:, :2] + b1[:, 2:]) / 2, (b2[:, :2] + b2[:, 2:]) / 2
    nearest = np.min(np.linalg.norm(c2[:, None] - c1[None], axis=2), axis=1)
    assert np.median(nearest) < 2.0, np.median(nearest)
    assert abs(np.median(b2[:, 2] - b2[:, 0]) - np.median(b1[:, 2] - b1[:, 0])) < 4.0


def test_auto_scale_follows_the_size_of_a_car_in_pixels(flight_dir: Path) -> None:
    flight = _flight(flight_dir)
    info = probe(flight.video)
    cal = fit_homography([g.pixel for g in flight.gcps], [g.world for g in flight.gcps])
    mpp = coarsest_metres_per_px(flight, info, cal)
    car_px = 4.5 / mpp
    assert 110 < car_px < 140  # 30 m at 1280 px wide
    auto = detection_scale(flight, info, cal)
    assert auto == np.ceil(AUTO_CAR_PX / car_px * 8) / 8
    assert auto * car_px >= AUTO_CAR_PX
    # Without a calibration, with another detector and with deepsort: full resolution.
    assert detection_scale(flight, info, None) == 1.0
    assert detection_scale(_flight(flight_dir, name="onnx"), info, cal) == 1.0
    deep = dataclasses.replace(
        flight, settings=dataclasses.replace(flight.settings, tracker=dataclasses.replace(flight.settings.tracker, name="deepsort"))
    )
    assert detection_scale(deep, info, cal) == 1.0
    assert detection_scale(_flight(flight_dir, scale=0.25), info, cal) == 0.25
    with pytest.raises(RecipeError, match=r"detector\.scale"):
        detection_scale(
            dataclasses.replace(deep, settings=dataclasses.replace(deep.settings, detector=_flight(flight_dir, scale=0.5).settings.detector)),
            info,
            cal,
        )


def test_auto_scale_is_one_where_cars_are_small(flight_dir: Path) -> None:
    flight = _flight(flight_dir)
    info = probe(flight.video)
    cal = fit_homography([g.pixel for g in flight.gcps], [g.world for g in flight.gcps])
    # The same ground seen with a third of the pixels: cars of about 30 px.
    coarse = dataclasses.replace(cal, H=cal.H @ np.diag([3.0, 3.0, 1.0]))
    assert detection_scale(flight, info, coarse) == 1.0


def test_reduced_registration_matches_the_true_motion(flight_dir: Path) -> None:
    video = flight_dir / "video.mp4"
    truth = true_frame_homographies(SPEC)
    small = (640, 360)
    _, (ref,) = next(iter_frame_views(video, [View(*small, "gray")], 0, 1))
    reg = Registrar(ref, full_size=SPEC.resolution)
    errors = [
        registration_error_px(reg.register(img, i).H, truth[i], SPEC.resolution)
        for i, (img,) in iter_frame_views(video, [View(*small, "gray")], 0, 30)
    ]
    assert np.median(errors) < 0.5 and max(errors) < 1.0, errors


def test_views_are_scaled_while_decoding(flight_dir: Path) -> None:
    video = flight_dir / "video.mp4"
    views = [View(1280, 720, "bgr24"), View(320, 180, "gray"), View(640, 360, "bgr24", when=lambda i: i % 2 == 0)]
    got = list(iter_frame_views(video, views, 2, 6))
    assert [i for i, _ in got] == [2, 3, 4, 5]
    full = dict(iter_frames(video, 2, 6))
    for i, (a, b, c) in got:
        np.testing.assert_array_equal(a, full[i])
        assert b.shape == (180, 320) and b.dtype == np.uint8
        assert (c is None) == (i % 2 == 1)
        if c is not None:
            assert c.shape == (360, 640, 3)
            # An area-scaled picture of the same frame.
            ref = full[i].reshape(360, 2, 640, 2, 3).mean(axis=(1, 3))
            assert np.abs(c.astype(float) - ref).mean() < 4.0


def test_prefetch_keeps_order_raises_and_stops() -> None:
    assert list(prefetch(iter(range(50)), depth=2)) == list(range(50))

    def failing():
        yield 1
        raise ValueError("broken at 2")

    with pytest.raises(ValueError, match="broken at 2"):
        list(prefetch(failing()))
    produced = []

    def endless():
        k = 0
        while True:
            produced.append(k)
            yield k
            k += 1

    it = prefetch(endless(), depth=2)
    assert next(it) == 0
    it.close()  # the thread stops: no further items are made
    n = len(produced)
    assert n <= 5


def test_background_samples_fall_back_to_every_frame_on_a_short_clip(flight_dir: Path) -> None:
    flight = _flight(flight_dir, background_frames=12)
    info = probe(flight.video)
    # 30 frames: the I- and P-frames alone (about every fourth) give fewer than 12 distinct samples.
    sparse = [i for i, _ in iter_sparse_frames(flight.video, 0, 30, "BIDIR")]
    assert len(sparse) < 12
    samples, valid = background_samples(flight, flight.video, info, 0, 30, (640, 360))
    assert len(samples) == 12 and all(s.shape == (360, 640, 3) for s in samples)
    assert len(valid) == 12 and all(v is None or v.shape == (360, 640) for v in valid)
    # On the whole clip with 5 samples, the sparse frames are enough.
    few, _ = background_samples(_flight(flight_dir, background_frames=5), flight.video, info, 0, 30, (320, 180))
    assert len(few) == 5 and few[0].shape == (180, 320, 3)
