"""End to end: a synthetic flight built into validated tables that match its truth."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner

import dtdata
from dtdata.cli import main
from dtdata.errors import InputError
from dtdata.evaluate import evaluate_kinematics
from tests.conftest import write_recipe

SYNTH = {"altitude": 50, "view": "top-down", "resolution": "1280x720", "seconds": 4, "density": "moderate", "seed": 3}


@pytest.fixture(scope="module")
def built(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("build")
    recipe = write_recipe(
        root,
        {
            "dataset": {"name": "e2e", "output": "out"},
            "flights": [
                {
                    "id": "f1",
                    "synthetic": SYNTH,
                    "location": {"id": "test-road", "speed_limit_kmh": 120, "date": "2026-12-14", "start_time": "09:30"},
                }
            ],
        },
    )
    res = CliRunner().invoke(main, ["-q", "build", str(recipe)])
    assert res.exit_code == 0, res.output
    return root / "out"


def test_tracks_match_the_truth(built: Path) -> None:
    m = evaluate_kinematics(built / "f1")
    assert m["trueVehicles"] >= 8
    assert m["foundFraction"] >= 0.9, m
    assert m["speedErrorMedianKmh"] < 3.0, m
    assert m["positionErrorMedianM"] < 0.5, m
    assert m["rowPrecision"] > 0.9, m


def test_lanes_and_preceding_vehicles_match_the_truth(built: Path) -> None:
    m = evaluate_kinematics(built / "f1", min_track_seconds=2.0)
    assert m["laneIdAccuracy"] >= 0.98, m
    assert m["precedingIdAccuracy"] >= 0.95, m
    tracks, meta, rec = dtdata.load(built / "f1")
    assert rec.loc[0, "numLanes"] == 6
    assert meta["numLaneChanges"].notna().all()
    has_prec = tracks["precedingId"].notna()
    assert has_prec.any() and (tracks.loc[has_prec, "dhw"].notna()).all()
    manifest = json.loads((built / "f1" / "manifest.json").read_text())
    assert manifest["lanes"]["source"] == "inferred" and len(manifest["lanes"]["lanes"]) == 6
    # lanes.geojson holds the same lanes, in the tracks' ground metres (no lat/lon GCPs here).
    from dtdata.dataset.lane_maps import read_lanes_geojson

    geojson = json.loads((built / "f1" / "lanes.geojson").read_text())
    assert geojson["dtdataCoordinates"] == "local-metres" and len(geojson["features"]) == 6
    for ln, entry in zip(read_lanes_geojson(built / "f1" / "lanes.geojson").lanes, manifest["lanes"]["lanes"], strict=True):
        assert ln.id == entry["id"] and ln.centerline == pytest.approx(np.array(entry["centerline"]), abs=1e-3)


def test_an_unused_lane_is_read_from_the_lane_lines_of_the_reference_frame(built: Path) -> None:
    from dtdata.dataset.lane_inference import infer_lanes
    from dtdata.geometry.calibrate import Calibration
    from dtdata.stages.tables import picture_sampler
    from dtdata.video.decode import iter_frames

    manifest = json.loads((built / "f1" / "manifest.json").read_text())
    H = np.array(json.loads((built / "f1" / "calibration.json").read_text())["homography"])
    cal = Calibration(H, np.zeros((4, 2)), np.zeros((4, 2)), np.zeros(4))
    picture = picture_sampler(next(iter_frames(manifest["inputs"]["video"]["path"], 0, 1))[1], cal)
    tracks = dtdata.load(built / "f1").tracks
    # As if nobody had driven in lane 4, the inner lane of the -x carriageway.
    rest = tracks[tracks["laneId"] != 4]
    xy, vxy = rest[["xCenter", "yCenter"]].to_numpy(), rest[["xVelocity", "yVelocity"]].to_numpy()
    assert len(infer_lanes(xy, vxy).lanes) == 5
    lanes = infer_lanes(xy, vxy, picture)
    built_centres = [np.mean(np.array(ln["centerline"])[:, 1]) for ln in manifest["lanes"]["lanes"]]
    assert [np.mean(ln.centerline[:, 1]) for ln in lanes.lanes] == pytest.approx(built_centres, abs=0.15)
    assert len(lanes.warnings) == 1 and "no vehicle used it" in lanes.warnings[0]


def test_output_validates_and_loads(built: Path) -> None:
    res = CliRunner().invoke(main, ["validate", str(built)])
    assert res.exit_code == 0, res.output
    tracks, meta, rec = dtdata.load(built / "f1")
    assert list(tracks.columns[:3]) == ["frame", "time", "trackId"]
    assert rec.loc[0, "recordingId"] == "f1" and rec.loc[0, "datasetName"] == "e2e"
    assert rec.loc[0, "speedLimit"] == pytest.approx(120 / 3.6)
    assert rec.loc[0, "date"] == "2026-12-14" and rec.loc[0, "startTime"] == "09:30"
    assert rec.loc[0, "numFrames"] == 120 and rec.loc[0, "frameRate"] == pytest.approx(30.0)
    assert sorted(meta.trackId) == list(range(1, len(meta) + 1))
    assert rec.loc[0, "gcpRmse"] < 0.01
    # A dataset folder loads as a whole, with the recording id on every row.
    whole = dtdata.load(built)
    assert set(whole.tracks.recordingId) == {"f1"} and len(whole.tracks) == len(tracks)


def test_each_row_can_be_found_in_the_video(built: Path) -> None:
    tracks, _, _ = dtdata.load(built / "f1")
    manifest = json.loads((built / "f1" / "manifest.json").read_text())
    truth = pq.read_table(manifest["inputs"]["truth"]["path"]).to_pandas()
    rows = tracks[tracks.bboxLeft.notna()]
    merged = rows.merge(truth, on="frame", suffixes=("", "_t"))
    d = np.hypot(merged.xCenter - merged.xCenter_t, merged.yCenter - merged.yCenter_t)
    best = merged[d < 1.0]
    cx = best.bboxLeft + best.bboxWidth / 2
    cx_t = best.bboxLeft_t + best.bboxWidth_t / 2
    assert len(best) > 0.9 * len(rows)
    assert np.median(np.abs(cx - cx_t)) < 2.0  # pixels of the frame itself


def test_manifest_records_provenance(built: Path) -> None:
    m = json.loads((built / "f1" / "manifest.json").read_text())
    assert m["dtdataVersion"] == dtdata.__version__
    assert len(m["recipe"]["sha256"]) == 64 and len(m["inputs"]["video"]["sha256"]) == 64
    assert set(m["schemaVersions"]) == {"tracks", "tracksMeta", "recordingMeta", "frames"}
    assert {"register", "detect+track", "kinematics", "write"} <= set(m["timings"])
    assert m["calibration"]["numGcps"] >= 6


def test_failed_rebuild_leaves_the_earlier_build_untouched(built: Path, tmp_path: Path) -> None:
    out = tmp_path / "copy"
    shutil.copytree(built, out)
    before = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    recipe = write_recipe(
        tmp_path,
        {
            "dataset": {"name": "e2e", "output": str(out)},
            "flights": [
                {"id": "f1", "synthetic": SYNTH},
                {"id": "f2", "video": "gone.mp4", "altitude": 50, "view": "top-down",
                 "gcps": [{"pixel": [0, 0], "world": [0, 0]}, {"pixel": [10, 0], "world": [1, 0]},
                          {"pixel": [10, 10], "world": [1, 1]}, {"pixel": [0, 10], "world": [0, 1]}]},
            ],
        },
    )  # fmt: skip
    with pytest.raises(InputError, match="gone.mp4: video file not found"):
        dtdata.build(recipe)
    after = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    assert after == before


def test_synth_recipe_builds_with_a_time_window(tmp_path: Path) -> None:
    out = tmp_path / "s"
    res = CliRunner().invoke(
        main, ["-q", "synth", "--seconds", "3", "--resolution", "1280x720", "--seed", "7", "--out", str(out)]
    )
    assert res.exit_code == 0, res.output
    for name in ("video.mp4", "truth.parquet", "gt.txt", "recipe.yaml"):
        assert (out / name).is_file(), name
    text = (out / "recipe.yaml").read_text()
    (out / "recipe.yaml").write_text(text.replace("  video: video.mp4", "  video: video.mp4\n  start: 1.0\n  end: 3.0"))
    result = dtdata.build(out / "recipe.yaml")
    rec_dir = result.recordings[0].folder
    tracks, meta, rec = dtdata.load(rec_dir)
    assert rec.loc[0, "videoStart"] == pytest.approx(1.0)
    assert rec.loc[0, "numFrames"] == 60 and tracks.frame.max() < 60
    assert dtdata.validate(rec_dir).ok
    m = evaluate_kinematics(rec_dir)
    assert m["foundFraction"] >= 0.9 and m["speedErrorMedianKmh"] < 3.0, m


def test_tables_use_nulls_not_sentinels(built: Path) -> None:
    t = pq.read_table(built / "f1" / "tracks.parquet")
    interp = t.column("interpolated").to_numpy()
    left = t.column("bboxLeft")
    # Rows without a box are interpolated; interpolated rows may keep a box
    # (a detection set aside as an outlier), never the other way round.
    no_box = left.is_null().to_numpy(zero_copy_only=False)
    assert not (no_box & ~interp).any()
    df = pd.read_parquet(built / "f1" / "tracksMeta.parquet")
    assert (df["numDetections"] <= df["numFrames"]).all()


def test_frames_table_keeps_each_frames_registration(built: Path) -> None:
    frames = pd.read_parquet(built / "f1" / "frames.parquet")
    _, _, rec = dtdata.load(built / "f1")
    assert frames.frame.tolist() == list(range(rec.loc[0, "numFrames"]))
    assert not frames.registrationDegraded.any()
    assert frames.errorPx.median() < 0.3 and (frames.inliers >= 12).all()
    assert frames.loc[0, ["h11", "h22", "h33"]].tolist() == [1.0, 1.0, 1.0]
    assert dtdata.validate(built / "f1").ok


def test_rows_carry_their_position_uncertainty(built: Path) -> None:
    tracks, meta, rec = dtdata.load(built / "f1")
    assert tracks.positionStd.notna().all() and (tracks.positionStd < 0.2).all()
    assert meta.meanPositionStd.notna().all()
    assert rec.loc[0, "medianPositionStd"] == pytest.approx(tracks.positionStd.median())
    report = json.loads((built / "f1" / "calibration.json").read_text())
    assert report["numGcps"] >= 6 and report["rmseM"] < 0.01 and len(report["gcps"]) == report["numGcps"]
    assert (built / "f1" / "calibration.png").is_file()
