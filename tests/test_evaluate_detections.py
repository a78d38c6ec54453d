"""`dtdata evaluate detections`: precision, recall and AP per class."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from dtdata.cli import main
from dtdata.detect.metrics import FrameBoxes, evaluate_detections

GT = "1,1,0,0,10,10,1,1,1\n1,2,50,50,10,10,1,1,1\n2,1,1,0,10,10,1,1,1\n2,3,100,100,40,10,1,3,1\n"
# frame 1: both cars found; frame 2: the car found, the truck missed (wrong place),
# and one false car far away.
PRED = "1,-1,0,0,10,10,0.9\n1,-1,51,50,10,10,0.8\n2,-1,1,1,10,10,0.7\n2,-1,160,100,40,10,0.6\n2,-1,300,300,5,5,0.5\n"


def test_cli_reports_per_class_metrics(tmp_path: Path) -> None:
    (tmp_path / "gt.txt").write_text(GT)
    # Predictions carry a class in the 8th column too: 1 car, 3 truck.
    pred = "".join(line + f",{c}\n" for line, c in zip(PRED.splitlines(), [1, 1, 1, 3, 1], strict=True))
    (tmp_path / "pred.txt").write_text(pred)
    out = tmp_path / "m.json"
    res = CliRunner().invoke(
        main, ["evaluate", "detections", str(tmp_path / "pred.txt"), "--truth", str(tmp_path / "gt.txt"), "--json", str(out)]
    )
    assert res.exit_code == 0, res.output
    m = json.loads(out.read_text())
    assert m["car"]["tp"] == 3 and m["car"]["fp"] == 1 and m["car"]["fn"] == 0
    assert m["truck"]["tp"] == 0 and m["truck"]["fn"] == 1 and m["truck"]["recall"] == 0.0
    assert m["all"]["precision"] == pytest.approx(3 / 5) and m["all"]["recall"] == pytest.approx(3 / 4)
    assert "car" in res.output and "AP50" in res.output


def test_yolo_truth_needs_the_frame_size(tmp_path: Path) -> None:
    labels = tmp_path / "labels"
    labels.mkdir()
    (labels / "v_1.txt").write_text("0 0.5 0.5 0.1 0.1\n")
    res = CliRunner().invoke(main, ["evaluate", "detections", str(labels), "--format", "yolo", "--truth", str(labels), "--truth-format", "yolo"])
    assert res.exit_code != 0 and "frame size is needed" in res.output
    res = CliRunner().invoke(
        main,
        ["evaluate", "detections", str(labels), "--format", "yolo", "--truth", str(labels), "--truth-format", "yolo", "--frame-size", "100x100", "--names", "car"],
    )
    assert res.exit_code == 0 and "car" in res.output, res.output


def test_average_precision_follows_the_ranking() -> None:
    gt = np.array([[0, 0, 10, 10], [20, 20, 30, 30.0]])
    pred = np.array([[50, 50, 60, 60], [0, 0, 10, 10], [20, 20, 30, 30.0]])
    lab = np.array(["car"] * 3, object)
    fb = FrameBoxes(pred, np.array([0.9, 0.8, 0.7]), lab, gt, lab[:2], np.zeros(2, bool))
    m = evaluate_detections([fb])["car"]
    # The false box ranks first: precision is 2/3 at full recall, the envelope 2/3 everywhere.
    assert m.ap50 == pytest.approx(2 / 3, abs=1e-9) and m.ap50_95 == pytest.approx(2 / 3, abs=1e-9)
    fb2 = FrameBoxes(pred, np.array([0.1, 0.8, 0.7]), lab, gt, lab[:2], np.zeros(2, bool))
    assert evaluate_detections([fb2])["car"].ap50 == pytest.approx(1.0)
