"""render_flight: the files a user gets, their shape, and determinism."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
import yaml

from dtdata.synth import MOT_CLASS_IDS, SynthResult, SynthSpec, render_flight

from .conftest import decode


def test_writes_the_four_files_and_nothing_else(topdown: SynthResult) -> None:
    names = sorted(p.name for p in topdown.out_dir.iterdir())
    assert names == ["gt.txt", "recipe.yaml", "truth.parquet", "video.mp4"]
    assert topdown.video == topdown.out_dir / "video.mp4"


def test_progress_counts_every_frame(
    topdown_run: tuple[SynthResult, list[tuple[int, int]]],
) -> None:
    res, calls = topdown_run
    assert calls == [(k, res.num_frames) for k in range(1, res.num_frames + 1)]


def test_video_has_every_frame_at_the_right_size(topdown: SynthResult) -> None:
    frames = decode(topdown.video)
    assert len(frames) == topdown.num_frames == 60
    assert frames[0].shape == (360, 640, 3)


def test_same_seed_same_flight_other_seed_other_flight(
    topdown: SynthResult, topdown_truth: pd.DataFrame, topdown_spec: SynthSpec, tmp_path
) -> None:
    again = render_flight(topdown_spec, tmp_path / "again")
    pd.testing.assert_frame_equal(pd.read_parquet(again.truth), topdown_truth)
    assert again.gcps == topdown.gcps
    assert again.recipe.read_text() == topdown.recipe.read_text()
    other = render_flight(SynthSpec(seconds=0.5, resolution=(640, 360), seed=4), tmp_path / "other")
    first = topdown_truth[topdown_truth.frame < 15].reset_index(drop=True)
    assert not first.equals(pd.read_parquet(other.truth))
    assert other.gcps != topdown.gcps


def test_recipe_has_the_documented_shape(topdown: SynthResult, topdown_spec: SynthSpec) -> None:
    recipe = yaml.safe_load(topdown.recipe.read_text())
    assert recipe["dataset"] == {"name": "synth-50m-top-down-moderate-s3", "output": "build"}
    (flight,) = recipe["flights"]
    assert flight["id"] == "synth"
    assert (flight["video"], flight["truth"]) == ("video.mp4", "truth.parquet")
    assert flight["altitude"] == 50.0 and flight["view"] == "top-down"
    assert flight["location"] == {
        "id": "synthetic",
        "speed_limit_kmh": 130,
        "date": "2026-12-14",
        "start_time": "12:00",
    }
    assert 6 <= len(flight["gcps"]) <= 10
    for g, (px, world) in zip(flight["gcps"], topdown.gcps, strict=True):
        assert g == {"pixel": list(px), "world": list(world)}
        assert all(type(v) is float for v in g["pixel"] + g["world"])


def test_recipe_loads_with_dtdata(topdown: SynthResult) -> None:
    from dtdata.recipe import load_recipe

    recipe = load_recipe(topdown.recipe)
    (flight,) = recipe.flights
    assert flight.video == topdown.video
    assert len(flight.gcps) == len(topdown.gcps)


def test_dataset_name_and_flight_id_can_be_chosen(tmp_path) -> None:
    spec = SynthSpec(seconds=0.2, resolution=(320, 180))
    res = render_flight(spec, tmp_path, dataset_name="mine", flight_id="f7")
    recipe = yaml.safe_load(res.recipe.read_text())
    assert recipe["dataset"]["name"] == "mine" and recipe["flights"][0]["id"] == "f7"


def test_truth_columns_types_and_metadata(
    topdown: SynthResult, topdown_truth: pd.DataFrame, topdown_spec: SynthSpec
) -> None:
    table = pq.read_table(topdown.truth)
    expected = [
        "frame",
        "time",
        "trackId",
        "class",
        "xCenter",
        "yCenter",
        "heading",
        "length",
        "width",
        "height",
        "xVelocity",
        "yVelocity",
        "speed",
        "xAcceleration",
        "yAcceleration",
        "laneIndex",
        "bboxLeft",
        "bboxTop",
        "bboxWidth",
        "bboxHeight",
        "visibility",
        "uRef",
        "vRef",
    ]
    assert table.schema.names == expected
    assert str(table.schema.field("frame").type) == "int32"
    assert str(table.schema.field("trackId").type) == "int32"
    assert str(table.schema.field("class").type) == "string"
    meta = json.loads(table.schema.metadata[b"dtdata.synth.spec"])
    assert meta["seed"] == topdown_spec.seed and meta["resolution"] == [640, 360]
    t = topdown_truth
    assert np.allclose(t["time"], t["frame"] / 30.0)
    assert sorted(t["trackId"].unique()) == list(range(1, t["trackId"].max() + 1))
    assert set(t["class"]) <= {"car", "van", "truck", "bus", "motorcycle"}
    assert t.groupby("frame").size().min() >= 1
    assert not t.duplicated(["frame", "trackId"]).any()


def test_gt_txt_mirrors_truth_in_motchallenge_form(
    topdown: SynthResult, topdown_truth: pd.DataFrame
) -> None:
    gt = pd.read_csv(
        topdown.gt, header=None, names=["frame", "id", "l", "t", "w", "h", "conf", "cls", "vis"]
    )
    t = topdown_truth
    assert len(gt) == len(t)
    assert np.array_equal(gt["frame"], t["frame"] + 1)
    assert np.array_equal(gt["id"], t["trackId"])
    assert np.allclose(
        gt[["l", "t", "w", "h"]].to_numpy(),
        t[["bboxLeft", "bboxTop", "bboxWidth", "bboxHeight"]].to_numpy(),
        atol=6e-4,
    )
    assert (gt["conf"] == 1).all()
    assert np.array_equal(gt["cls"], t["class"].map(MOT_CLASS_IDS))


def test_an_interrupted_render_leaves_no_files(tmp_path) -> None:
    def stop(done: int, total: int) -> None:
        if done == 3:
            raise KeyboardInterrupt

    spec = SynthSpec(seconds=0.5, resolution=(320, 180))
    with pytest.raises(KeyboardInterrupt):
        render_flight(spec, tmp_path, progress=stop)
    assert list(tmp_path.iterdir()) == []
