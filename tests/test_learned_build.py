"""A build with ``detector: {name: learned}`` and the shipped model: a stop-and-go flight of the
built-in renderer (30 m, 640x360, 40 s at 2 fps, a queue at a red light), its detections
against the exact truth (queued vehicles included), the kinematics of the tracks, and the
manifest's record of the detector and model."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

import dtdata
from dtdata.detect.learned import default_model_path
from dtdata.detect.metrics import FrameBoxes, evaluate_detections
from dtdata.evaluate import evaluate_kinematics
from dtdata.synth import SynthSpec, render_flight

pytest.importorskip("onnxruntime")

# The shipped model on this flight (2026-12-25): precision 0.839, recall 0.935 (moving 0.931, stopped
# 0.977), 7 of 8 vehicles found, median position error 0.21 m, median speed error 0.43 km/h. The built-in
# renderer's flat vehicles are not what the model was trained on, and these floors sit below the targets
# of docs/accuracy.md, which the model does not reach here.
PRECISION, RECALL, STOPPED_RECALL = 0.78, 0.88, 0.93
FOUND, POSITION_M, SPEED_KMH = 0.74, 0.3, 0.7


@pytest.fixture(scope="module")
def build(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("learned")
    spec = SynthSpec(
        altitude=30,
        seconds=40,
        fps=2,
        resolution=(640, 360),
        seed=4,
        density="moderate",
        red_light=(2.0, 12.0),
    )
    render_flight(spec, out)
    data = yaml.safe_load((out / "recipe.yaml").read_text())
    data["flights"][0]["detector"] = {"name": "learned"}
    (out / "recipe.yaml").write_text(yaml.safe_dump(data))
    dtdata.build(out / "recipe.yaml")
    return out


def _recording(folder: Path) -> Path:
    data = yaml.safe_load((folder / "recipe.yaml").read_text())
    return folder / data["dataset"]["output"] / data["flights"][0]["id"]


@pytest.fixture(scope="module")
def detections(build: Path) -> tuple[list[FrameBoxes], list[FrameBoxes], list[FrameBoxes]]:
    """The flight's learned detections in frame pixels against the truth: all, moving and stopped rows."""
    from dtdata.geometry.calibrate import fit_homography
    from dtdata.recipe import load_recipe
    from dtdata.stages.detection import iter_detections
    from dtdata.stages.frames import background_image, register_frames
    from dtdata.video.decode import probe
    from dtdata.video.warp import box_to_frame

    flight = load_recipe(build / "recipe.yaml").flights[0]
    info = probe(flight.video)
    cal = fit_homography([g.pixel for g in flight.gcps], [g.world for g in flight.gcps])
    transforms, samples, valid = register_frames(
        flight, flight.video, info, 0, info.num_frames, lambda *a: None
    )
    bg = background_image(flight, samples, valid)
    assert bg is None and not samples, "the learned detector needs no background"
    truth = pd.read_parquet(build / "truth.parquet")
    by_frame = dict(tuple(truth.groupby("frame")))
    out: tuple[list, list, list] = ([], [], [])
    for i, d in iter_detections(flight, flight.video, info, transforms, bg, None, 0, cal):
        boxes = np.array([box_to_frame(b, transforms[i].H) for b in d.boxes]).reshape(-1, 4)
        g = by_frame[i]
        gt = np.stack(
            [g.bboxLeft, g.bboxTop, g.bboxLeft + g.bboxWidth, g.bboxTop + g.bboxHeight], 1
        )
        ignore = g.visibility.to_numpy() < 0.9
        stopped = g.speed.to_numpy() < 0.5
        lab, glab = np.full(len(boxes), "vehicle", object), np.full(len(gt), "vehicle", object)
        for k, ign in enumerate((ignore, ignore | stopped, ignore | ~stopped)):
            out[k].append(FrameBoxes(boxes, d.scores, lab, gt, glab, ign))
    return out


def test_learned_detector_finds_moving_and_queued_vehicles(detections: tuple) -> None:
    a, m, s = (evaluate_detections(f, class_aware=False)["all"] for f in detections)
    assert s.num_gt > 30, "the red light should hold a queue"
    assert a.precision >= PRECISION and a.recall >= RECALL, a
    assert s.recall >= STOPPED_RECALL, s
    assert m.recall >= RECALL, m


def test_learned_build_tracks_and_kinematics(build: Path) -> None:
    m = evaluate_kinematics(_recording(build))
    assert m["foundFraction"] >= FOUND, m
    assert m["positionErrorMedianM"] <= POSITION_M, m
    assert m["speedErrorMedianKmh"] <= SPEED_KMH, m


def test_manifest_records_the_learned_detector_and_its_model(build: Path) -> None:
    import hashlib

    manifest = json.loads((_recording(build) / "manifest.json").read_text())
    det = manifest["detector"]
    assert det["name"] == "learned"
    model = default_model_path()
    assert Path(det["model"]["path"]) == model.resolve()
    assert det["model"]["sha256"] == hashlib.sha256(model.read_bytes()).hexdigest()
