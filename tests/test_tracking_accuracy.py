"""Tracking accuracy on synthetic flights, scored with `dtdata evaluate tracks`."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from click.testing import CliRunner

from dtdata.cli import main
from dtdata.synth import render_flight
from dtdata.synth.spec import SynthSpec
from dtdata.track import make_tracker
from dtdata.track.evaluation import evaluate_tracks
from dtdata.track.readers import TrackRows, read_tracks
from dtdata.types import Detections


@pytest.fixture(scope="module")
def dense_flight(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("dense")
    render_flight(SynthSpec(seconds=3, resolution=(640, 360), density="dense", seed=3), out)
    return out


@pytest.mark.parametrize("name", ["sort", "bytetrack", "deepsort", "ocsort"])
def test_true_boxes_as_detections_give_perfect_identities(dense_flight: Path, name: str) -> None:
    """Fed the true boxes, every tracker reproduces the true identities (IDF1 1.0)."""
    gt = read_tracks(dense_flight / "gt.txt", "gt")
    tracker = make_tracker(name)
    rows = []
    for f in range(int(gt.df.frame.max()) + 1):
        g = gt.df[gt.df.frame == f]
        boxes = g[["x1", "y1", "x2", "y2"]].to_numpy()
        rows += tracker.update(Detections(f, boxes, np.ones(len(boxes)), space="reference"))
    pred = TrackRows.from_tracker(rows, name)
    # A sliver of a vehicle leaving the frame (under 10 % in view) is not scored.
    m = evaluate_tracks(gt, pred, min_visibility=0.1)
    assert gt.df.id.nunique() > 20
    assert m["idf1"] == 1.0 and m["num_switches"] == 0 and m["hota"] > 0.99


def test_build_then_evaluate_tracks_at_50m(tmp_path: Path) -> None:
    """What a user runs: build a synthetic 50 m flight, then score its tracks (pixels and metres)."""
    recipe = {
        "dataset": {"name": "acc", "output": "out"},
        # A lower threshold and a larger closing keep grey cars (close to the
        # road's colour) in one piece; see docs/benchmarks.md, "Tracking".
        "defaults": {"detector": {"threshold": 15, "morph_kernel_px": 7}},
        "flights": [
            {
                "id": "f50",
                "synthetic": {
                    "altitude": 50, "view": "top-down", "seconds": 3, "fps": 30,
                    "resolution": "960x540", "density": "moderate", "seed": 1,
                },
            }
        ],
    }
    path = tmp_path / "recipe.yaml"
    path.write_text(yaml.safe_dump(recipe))
    r = CliRunner().invoke(main, ["-q", "build", str(path)])
    assert r.exit_code == 0, r.output
    rec = tmp_path / "out" / "f50"
    truth = next((tmp_path / "out" / ".cache" / "synth").glob("f50-*")) / "truth.parquet"
    # The build leaves out boxes cut by the frame border, so truth that is not
    # fully in view is ignored (with any prediction on it).
    args = ["evaluate", "tracks", "--gt", str(truth), "--pred", str(rec), "--min-visibility", "0.99"]
    r = CliRunner().invoke(main, [*args, "--json", str(tmp_path / "img.json")])
    assert r.exit_code == 0, r.output
    img = json.loads((tmp_path / "img.json").read_text())
    assert img["idf1"] >= 0.90 and img["hota"] >= 0.75, img
    r = CliRunner().invoke(main, [*args, "--space", "ground", "--json", str(tmp_path / "ground.json")])
    assert r.exit_code == 0, r.output
    ground = json.loads((tmp_path / "ground.json").read_text())
    assert ground["idf1"] >= 0.90 and ground["motp"] < 0.5, ground
