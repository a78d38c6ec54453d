"""Detection inside a build: the built-in detector on stop-and-go traffic,
imported detections as the detector stage, and the HDF5 detection cache."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

import dtdata
from dtdata.detect.metrics import FrameBoxes, evaluate_detections
from dtdata.errors import InputError
from dtdata.evaluate import evaluate_kinematics
from dtdata.geometry.calibrate import fit_homography
from dtdata.recipe import load_recipe
from dtdata.stages.detection import iter_detections
from dtdata.stages.frames import register_frames
from dtdata.synth import SynthSpec, render_flight
from dtdata.video.background import modal_background
from dtdata.video.decode import probe
from dtdata.video.warp import box_to_frame


@pytest.fixture(scope="module")
def stop_and_go(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """30 m top-down, 640x360, 40 s at 2 fps; the light is red from 2 s to 12 s.

    The background is the median over the whole flight, so a stop must be
    short against the flight (as stops of under 20 s are in real flights of
    minutes)."""
    out = tmp_path_factory.mktemp("stopgo")
    spec = SynthSpec(
        altitude=30, seconds=40, fps=2, resolution=(640, 360), seed=4, density="moderate", red_light=(2.0, 12.0)
    )
    render_flight(spec, out)
    return out


@pytest.fixture(scope="module")
def detections(stop_and_go: Path) -> list:
    return _detect(stop_and_go)


@pytest.fixture(scope="module")
def still_flight(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A short flight from a still camera, built without registration (fast)."""
    out = tmp_path_factory.mktemp("still")
    render_flight(SynthSpec(altitude=30, seconds=4, fps=10, resolution=(640, 360), jitter=0, seed=5), out)
    data = yaml.safe_load((out / "recipe.yaml").read_text())
    data["flights"][0]["stabilization"] = {"enabled": False}
    (out / "recipe.yaml").write_text(yaml.safe_dump(data))
    return out


def _detect(folder: Path) -> list[FrameBoxes]:
    flight = load_recipe(folder / "recipe.yaml").flights[0]
    info = probe(flight.video)
    cal = fit_homography([g.pixel for g in flight.gcps], [g.world for g in flight.gcps])
    transforms, samples, valid = register_frames(flight, flight.video, info, 0, info.num_frames, lambda *a: None)
    bg = modal_background(samples, valid=valid)
    truth = pd.read_parquet(folder / "truth.parquet")
    by_frame = dict(tuple(truth.groupby("frame")))
    out = []
    for i, d in iter_detections(flight, flight.video, info, transforms, bg, None, 0, cal):
        boxes = np.array([box_to_frame(b, transforms[i].H) for b in d.boxes]).reshape(-1, 4)
        g = by_frame[i]
        gt = np.stack([g.bboxLeft, g.bboxTop, g.bboxLeft + g.bboxWidth, g.bboxTop + g.bboxHeight], 1)
        stopped = g.speed.to_numpy() < 0.5
        out.append((boxes, d, gt, g.visibility.to_numpy() < 0.9, stopped))
    return out


def test_stopped_vehicles_are_still_found(detections: list) -> None:
    frames = detections
    lab = lambda n: np.full(n, "vehicle", object)  # noqa: E731
    stopped = [FrameBoxes(b, d.scores, lab(len(b)), gt, lab(len(gt)), ign | ~st) for b, d, gt, ign, st in frames]
    moving = [FrameBoxes(b, d.scores, lab(len(b)), gt, lab(len(gt)), ign | st) for b, d, gt, ign, st in frames]
    s = evaluate_detections(stopped, class_aware=False)["all"]
    m = evaluate_detections(moving, class_aware=False)["all"]
    assert s.num_gt > 30, "the red light should hold a queue"
    # The requirement for stop-and-go flights (docs/benchmarks.md): stopped recall at
    # least 0.90, four misses of these 43 boxes. Each of the first three vehicles in
    # the queue stands for 8 to 13 of them: one taken into the background crosses it.
    assert s.recall >= 0.9, s
    # Moving vehicles: the benchmark asks 0.95 of full-size flights; at 640x360 a
    # road-grey van in the queue is the main miss (recall about 0.90 of ~450 boxes),
    # so 0.85 leaves 20 boxes for noise while a lost vehicle class or lane crosses it.
    assert m.recall >= 0.85 and m.precision >= 0.9, m


def test_detections_carry_oriented_boxes_and_classes(detections: list) -> None:
    frames = detections
    d = next(d for _, d, *_ in frames[20:] if len(d) >= 3)
    assert d.oriented is not None and d.oriented.shape == (len(d), 5)
    assert (d.oriented[:, 2] >= d.oriented[:, 3]).all()  # length >= width
    # Vehicles drive along x: long sides nearly horizontal.
    assert np.median(np.abs(d.oriented[:, 4])) < 10
    assert set(d.labels) <= {"car", "van", "truck", "bus", "motorcycle"} and "car" in set(d.labels)


def _file_recipe(folder: Path, detector: dict) -> Path:
    data = yaml.safe_load((folder / "recipe.yaml").read_text())
    data["dataset"]["output"] = "out-file"
    data["flights"][0]["detector"] = detector
    path = folder / "recipe-file.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_imported_detections_drive_the_build(still_flight: Path) -> None:
    recipe = _file_recipe(still_flight, {"name": "file", "path": "gt.txt", "format": "mot"})
    res = dtdata.build(recipe)
    m = evaluate_kinematics(res.recordings[0].folder, still_flight / "truth.parquet")
    assert m["foundFraction"] >= 0.9, m
    assert m["positionErrorMedianM"] < 0.5, m


def test_malformed_imported_file_names_the_line(still_flight: Path, tmp_path: Path) -> None:
    lines = (still_flight / "gt.txt").read_text().splitlines()
    lines[4] = lines[4].replace(",", ";", 2)
    (still_flight / "bad.txt").write_text("\n".join(lines) + "\n")
    recipe = _file_recipe(still_flight, {"name": "file", "path": "bad.txt", "format": "mot"})
    with pytest.raises(InputError, match=r"bad\.txt: line 5: '[0-9.;]+' is not a number"):
        dtdata.build(recipe, out=tmp_path / "o")
    assert not (tmp_path / "o" / "synth").exists()


def test_second_build_reads_the_detection_cache(
    still_flight: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from dtdata.stages import detection

    # Count the frames the detector is asked about (one flight builds in this process).
    seen: list[int] = []
    make = detection.make_detector

    def counting_detector(*args, **kwargs):
        detector = make(*args, **kwargs)
        detect = detector.detect

        def counted(frame, index, *rest, **kw):
            seen.append(index)
            return detect(frame, index, *rest, **kw)

        monkeypatch.setattr(detector, "detect", counted)
        return detector

    monkeypatch.setattr(detection, "make_detector", counting_detector)
    recipe = still_flight / "recipe.yaml"
    first = dtdata.build(recipe, out=tmp_path / "o", jobs=1).recordings[0]
    cache = tmp_path / "o" / ".cache" / "detections" / "synth.h5"
    assert cache.is_file()
    assert sorted(seen) == list(range(probe(still_flight / "video.mp4").num_frames))  # every frame detected once
    # Reuse the cache folder of the first build: detection is skipped and the result is the same.
    (tmp_path / "o" / "synth").rename(tmp_path / "old")
    # Without the tracking stage's own cache (as after a change of tracker settings).
    shutil.rmtree(tmp_path / "o" / ".cache" / "stages")
    seen.clear()
    again = dtdata.build(recipe, out=tmp_path / "o", jobs=1).recordings[0]
    assert again.reused == () and not again.skipped  # tracked again ...
    assert seen == []  # ... from the cached detections: no frame went to the detector
    assert again.num_tracks == first.num_tracks
    pd.testing.assert_frame_equal(
        pd.read_parquet(again.folder / "tracks.parquet"), pd.read_parquet(tmp_path / "old" / "tracks.parquet")
    )


def test_cache_folder_of_another_version_is_not_read(
    still_flight: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import h5py

    recipe = still_flight / "recipe.yaml"
    first = dtdata.build(recipe, out=tmp_path / "o").recordings[0]
    monkeypatch.setattr(dtdata, "__version__", "0.0.0+other")
    again = dtdata.build(recipe, out=tmp_path / "o").recordings[0]
    # Neither the tracking stage nor the detections of the other version are reused:
    # the flight is rebuilt and its detections are stored under a second key.
    assert not again.skipped and again.reused == ()
    with h5py.File(tmp_path / "o" / ".cache" / "detections" / "synth.h5", "r") as f:
        assert len(f) == 2
    assert again.num_tracks == first.num_tracks



def test_cache_of_another_checkout_of_the_same_version_is_not_read(
    still_flight: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # Two checkouts of one version at different commits (the detector changed in
    # between) differ in their source's digest: the second does not read the first's cache.
    import h5py

    from dtdata import resources

    recipe = still_flight / "recipe.yaml"
    first = dtdata.build(recipe, out=tmp_path / "o").recordings[0]
    same = dtdata.build(recipe, out=tmp_path / "o").recordings[0]
    assert same.skipped
    monkeypatch.setattr(resources, "_source_digest", lambda: "0" * 12)
    again = dtdata.build(recipe, out=tmp_path / "o").recordings[0]
    assert not again.skipped and again.reused == ()
    with h5py.File(tmp_path / "o" / ".cache" / "detections" / "synth.h5", "r") as f:
        assert len(f) == 2
    assert again.num_tracks == first.num_tracks


def _tracks_only_recipe(folder: Path, drop: str | None = None) -> Path:
    data = yaml.safe_load((folder / "recipe.yaml").read_text())
    f = data["flights"][0]
    f.pop("video")
    f.pop("stabilization", None)
    f.update({"tracks": {"path": "gt.txt", "format": "mot"}, "frame_size": [640, 360], "fps": 10})
    if drop:
        f.pop(drop)
    data["dataset"]["output"] = "out-tracks"
    path = folder / "recipe-tracks.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_flight_of_imported_tracks_without_video(still_flight: Path) -> None:
    res = dtdata.build(_tracks_only_recipe(still_flight))
    rec = res.recordings[0]
    tracks, meta, recmeta = dtdata.load(rec.folder)
    assert recmeta.loc[0, "frameRate"] == 10 and recmeta.loc[0, "frameWidth"] == 640
    m = evaluate_kinematics(rec.folder, still_flight / "truth.parquet")
    assert m["foundFraction"] >= 0.9 and m["positionErrorMedianM"] < 0.5, m


def test_tracks_without_video_need_frame_size_and_fps(still_flight: Path) -> None:
    from dtdata.errors import RecipeError

    with pytest.raises(RecipeError, match=r"flights\[0\]\.fps: required for a flight of imported tracks"):
        load_recipe(_tracks_only_recipe(still_flight, drop="fps"))


@pytest.fixture(scope="module")
def jitter_flight(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """50 m top-down with camera jitter: imported frame-pixel tracks go through the registration."""
    out = tmp_path_factory.mktemp("jitter")
    render_flight(SynthSpec(altitude=50, seconds=3, fps=10, resolution=(640, 360), jitter=1.0, seed=6), out)
    return out


@pytest.mark.parametrize("with_video", [False, True], ids=["reference-pixels", "video-registered"])
def test_imported_ground_truth_tracks_keep_every_identity(
    still_flight: Path, jitter_flight: Path, with_video: bool
) -> None:
    # The flight's own MOTChallenge ground truth, imported as its tracks and
    # built: every identity and every box of a vehicle wholly in view
    # survives calibration, registration, kinematics and the tables.
    from dtdata.track.evaluation import evaluate_tracks
    from dtdata.track.readers import read_tracks

    folder = jitter_flight if with_video else still_flight
    if with_video:
        data = yaml.safe_load((folder / "recipe.yaml").read_text())
        data["flights"][0]["tracks"] = {"path": "gt.txt", "format": "mot"}
        data["dataset"]["output"] = "out-gt"
        recipe = folder / "recipe-gt.yaml"
        recipe.write_text(yaml.safe_dump(data))
    else:
        recipe = _tracks_only_recipe(folder)
    rec = dtdata.build(recipe).recordings[0]
    gt = read_tracks(folder / "gt.txt", "gt")
    pred = read_tracks(rec.folder, "pred")
    m = evaluate_tracks(gt, pred, space="image", min_visibility=0.99)
    assert m["num_switches"] == 0, m
    assert m["idf1"] == pytest.approx(1.0) and m["recall"] == pytest.approx(1.0), m
    # Boxes cut by the border are not measurements: scored with them, recall drops.
    assert evaluate_tracks(gt, pred, space="image", min_visibility=0.0)["recall"] < 1.0


def test_detection_cache_keeps_blob_ids(tmp_path: Path) -> None:
    import h5py

    from dtdata.detect.cache import DetectionCache
    from dtdata.types import Detections

    cut = Detections(3, np.array([[0, 0, 10, 10], [10, 0, 20, 10.0]]), np.ones(2), space="reference", blob=[2, 2])
    plain = Detections(4, np.array([[5, 5, 9, 9.0]]), np.ones(1), space="reference")
    cache = DetectionCache(tmp_path, "f1")
    cache.store("with", [cut, Detections.empty(5, "reference")], {})
    cache.store("without", [plain], {})
    got = cache.load("with")
    assert got is not None
    np.testing.assert_array_equal(got[0].blob, [2, 2])
    assert got[1].blob is None and len(got[1]) == 0
    assert cache.load("without")[0].blob is None
    # A cache written before blob ids were kept is a miss, not detections without them.
    with h5py.File(cache.path, "a") as f:
        del f["with"]["blob"]
    assert cache.load("with") is None
