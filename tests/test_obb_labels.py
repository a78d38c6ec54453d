"""Oriented boxes: conversions and IoU, training label readers (YOLO OBB, DOTA, CVAT), YOLO OBB out, oriented evaluation."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from dtdata.boxes import (
    corners_to_oriented,
    iou_matrix,
    oriented_iou_matrix,
    oriented_to_axis,
    oriented_to_corners,
    wrap_angle,
)
from dtdata.cli import main
from dtdata.detect.metrics import (
    FrameBoxes,
    confusion_table,
    evaluate_detections,
    frames_from_rows,
    heading_errors,
    heading_summary,
)
from dtdata.errors import InputError
from dtdata.formats.detections import BoxRows, read_boxes
from dtdata.formats.labels import image_label_pairs, read_labels, write_yolo_obb, yolo_obb_lines

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
FRAME_27 = DATA / "drift" / "frame" / "A_frame_0027.txt"
SIZE = (3840, 2160)
NAMES = ["bus", "car", "truck"]


def _real(path: Path) -> Path:
    if not path.is_file():
        pytest.skip(f"real drone labels not found at {path} (the shared data folder is absent)")
    return path


def _obb_line(cls: int, oriented: list[float], size: tuple[int, int] = (1000, 500), conf: float | None = None) -> str:
    c = oriented_to_corners(np.array([oriented]))[0] / size
    tail = "" if conf is None else f" {conf}"
    return f"{cls} " + " ".join(f"{v:.8f}" for v in c.ravel()) + tail + "\n"


# -- conversions and IoU ---------------------------------------------------------------


def test_corners_and_oriented_boxes_round_trip() -> None:
    rng = np.random.default_rng(1)
    n = 200
    length = rng.uniform(20, 120, n)
    o = np.c_[rng.uniform(0, 3840, n), rng.uniform(0, 2160, n), length, length * rng.uniform(0.2, 0.8, n), rng.uniform(-89.9, 90, n)]
    corners = oriented_to_corners(o)
    back = corners_to_oriented(corners)
    np.testing.assert_allclose(back[:, :4], o[:, :4], atol=1e-3)
    np.testing.assert_allclose(back[:, 4], o[:, 4], atol=1e-3)
    # The corners' turning order does not matter.
    np.testing.assert_allclose(corners_to_oriented(corners[:, ::-1]), back, atol=1e-6)
    hull = oriented_to_axis(o)
    np.testing.assert_allclose(hull, np.c_[corners.min(axis=1), corners.max(axis=1)], atol=1e-9)
    # A box upright on screen has angle 90, never -90; length is the longer side.
    upright = corners_to_oriented(np.array([[[0, 0], [10, 0], [10, 40], [0, 40]]]))[0]
    np.testing.assert_allclose(upright, [5, 20, 40, 10, 90], atol=1e-9)
    assert wrap_angle(np.array([-90.0, 180.0, 135.0])).tolist() == [90.0, 0.0, -45.0]


def test_oriented_iou_of_known_rectangles() -> None:
    square = np.array([[100.0, 50.0, 10.0, 10.0, 30.0]])
    assert oriented_iou_matrix(square, square)[0, 0] == pytest.approx(1.0, abs=1e-6)
    # A square turned 45 degrees against its axis-aligned hull (twice its area): 1/2.
    turned = np.array([[0.0, 0.0, 10.0, 10.0, 45.0]])
    x1, y1, x2, y2 = oriented_to_axis(turned)[0]
    hull = np.array([[(x1 + x2) / 2, (y1 + y2) / 2, x2 - x1, y2 - y1, 0.0]])
    assert oriented_iou_matrix(turned, hull)[0, 0] == pytest.approx(0.5, abs=1e-5)
    # Far apart, touching along an edge, and of zero area: 0, not NaN.
    others = np.array([[500.0, 500, 10, 10, 0], [10.0, 0, 10, 10, 0], [0.0, 0, 10, 0, 0]])
    iou = oriented_iou_matrix(np.array([[0.0, 0, 10, 10, 0]]), others)
    assert iou.shape == (1, 3) and np.isfinite(iou).all() and iou.max() == pytest.approx(0.0, abs=1e-6)
    assert oriented_iou_matrix(np.zeros((0, 5)), square).shape == (0, 1)


def test_oriented_iou_agrees_with_the_axis_iou_for_unturned_boxes() -> None:
    rng = np.random.default_rng(2)
    xy, wh = rng.uniform(0, 100, (30, 2)), rng.uniform(5, 40, (30, 2))
    axis = np.c_[xy, xy + wh]
    o = np.c_[xy + wh / 2, wh, np.zeros(30)]
    np.testing.assert_allclose(oriented_iou_matrix(o[:15], o[15:]), iou_matrix(axis[:15], axis[15:]), atol=1e-5)


def test_oriented_iou_of_a_thousand_boxes_is_quick() -> None:
    rng = np.random.default_rng(3)
    n = 1000
    o = np.c_[rng.uniform(0, 3840, n), rng.uniform(0, 2160, n), rng.uniform(30, 80, n), rng.uniform(10, 25, n), rng.uniform(-90, 90, n)]
    t0 = time.perf_counter()
    iou = oriented_iou_matrix(o, o + [2, 1, 0, 0, 3])
    assert time.perf_counter() - t0 < 10.0  # about 0.1 s on one core: the axis-aligned prefilter does the work
    assert iou.shape == (n, n) and (np.diag(iou) > 0.5).all()


# -- readers ---------------------------------------------------------------------------


def test_real_frame_has_103_vehicles_of_plausible_size() -> None:
    rows = read_labels(_real(FRAME_27), "yolo-obb", SIZE, NAMES)
    assert len(rows) == 103 and rows.oriented is not None and rows.oriented.shape == (103, 5)
    length, width = rows.oriented[:, 2], rows.oriented[:, 3]
    assert (length >= 15).all() and (length <= 140).all() and (width <= length).all()
    assert (rows.frame == 0).all() and set(rows.labels) <= set(NAMES)
    # The boxes are the corners' axis-aligned hulls; the oriented boxes (the smallest
    # rectangles around the labelled quadrilaterals, not all exact rectangles) hold them.
    hull = oriented_to_axis(rows.oriented)
    assert (hull[:, :2] <= rows.boxes[:, :2] + 1e-3).all() and (hull[:, 2:] >= rows.boxes[:, 2:] - 1e-3).all()
    assert ((rows.oriented[:, 4] > -90) & (rows.oriented[:, 4] <= 90)).all()


def test_yolo_obb_folder_numbers_frames_by_name_and_reads_the_confidence(tmp_path: Path) -> None:
    (tmp_path / "img_0000.txt").write_text(_obb_line(1, [100, 100, 40, 20, 30], conf=0.4))
    (tmp_path / "img_0003.txt").write_text(_obb_line(0, [500, 250, 60, 20, -10]))
    rows = read_boxes(tmp_path, "yolo-obb", (1000, 500), {0: "bus", 1: "car"})
    assert rows.frame.tolist() == [0, 3] and rows.labels.tolist() == ["car", "bus"]
    assert rows.scores.tolist() == pytest.approx([0.4, 1.0])
    np.testing.assert_allclose(rows.oriented, [[100, 100, 40, 20, 30], [500, 250, 60, 20, -10]], atol=1e-4)
    det = rows.detections(3, rows.by_frame()[3])
    np.testing.assert_allclose(det.oriented, rows.oriented[1:], atol=1e-12)


def test_yolo_obb_write_read_round_trip(tmp_path: Path) -> None:
    rows = read_labels(_real(FRAME_27), "yolo-obb", SIZE, NAMES)
    out = tmp_path / "A_frame_0027.txt"
    write_yolo_obb(out, rows, SIZE, NAMES)
    again = read_labels(out, "yolo-obb", SIZE, NAMES)
    assert again.labels.tolist() == rows.labels.tolist()
    np.testing.assert_allclose(again.oriented[:, :4], rows.oriented[:, :4], atol=0.01)
    d = np.abs(again.oriented[:, 4] - rows.oriented[:, 4]) % 180
    assert np.minimum(d, 180 - d).max() < 0.05
    assert len(out.read_text().splitlines()[0].split()) == 10
    with pytest.raises(ValueError, match="class 'car' is not in the names"):
        yolo_obb_lines(rows, SIZE, ["bus"])


def test_dota_keeps_difficult_boxes_and_scoring_ignores_them(tmp_path: Path) -> None:
    gt = tmp_path / "P0001.txt"
    gt.write_text(
        "imagesource:GoogleEarth\ngsd:0.146\n"
        "10 10 50 10 50 30 10 30 small-vehicle 0\n"
        "200 200 260 200 260 230 200 230 large-vehicle 1\n"
    )
    rows = read_labels(gt, "dota")
    assert rows.labels.tolist() == ["small-vehicle", "large-vehicle"] and rows.ignore.tolist() == [False, True]
    np.testing.assert_allclose(rows.oriented[0], [30, 20, 40, 20, 0], atol=1e-4)
    np.testing.assert_allclose(rows.boxes[1], [200, 200, 260, 230])
    pred = tmp_path / "pred.txt"
    pred.write_text("10 10 50 10 50 30 10 30 small-vehicle 0\n")
    m = evaluate_detections(frames_from_rows(read_boxes(pred, "dota"), rows), iou_kind="oriented", class_aware=False)["all"]
    assert (m.num_gt, m.tp, m.fn, m.fp) == (1, 1, 0, 0)
    with pytest.raises(InputError, match=r"P0001\.txt: line 3: class 'small-vehicle' is not in --names \(car\)"):
        read_labels(gt, "dota", names=["car"])


CVAT_IMAGES = """<?xml version="1.0" encoding="utf-8"?>
<annotations>
  <version>1.1</version>
  <image id="0" name="a.jpg" width="640" height="480">
    <box label="car" occluded="0" xtl="80" ytl="90" xbr="120" ybr="110" rotation="90.0" z_order="0"/>
    <box label="bus" occluded="0" xtl="300" ytl="300" xbr="400" ybr="330" z_order="0"/>
  </image>
  <image id="4" name="b.jpg" width="640" height="480">
    <polygon label="truck" occluded="0" points="10,10;70,10;70,30;10,30" z_order="0"/>
  </image>
</annotations>
"""


def test_cvat_images_rotated_boxes_and_polygons_are_oriented(tmp_path: Path) -> None:
    p = tmp_path / "annotations.xml"
    p.write_text(CVAT_IMAGES)
    rows = read_labels(p, "cvat-images")
    assert rows.frame.tolist() == [0, 0, 4] and rows.labels.tolist() == ["car", "bus", "truck"]
    # A 40 x 20 box turned 90 degrees clockwise about its centre stands upright.
    np.testing.assert_allclose(rows.oriented[0], [100, 100, 40, 20, 90], atol=1e-9)
    np.testing.assert_allclose(rows.boxes[0], [90, 80, 110, 120], atol=1e-9)
    np.testing.assert_allclose(rows.oriented[1], [350, 315, 100, 30, 0])
    np.testing.assert_allclose(rows.oriented[2], [40, 20, 60, 20, 0], atol=1e-4)
    np.testing.assert_allclose(rows.boxes[2], [10, 10, 70, 30])
    video = tmp_path / "video.xml"
    video.write_text(
        '<annotations><track id="0" label="car">'
        '<box frame="2" outside="0" xtl="0" ytl="0" xbr="40" ybr="20" rotation="30"/></track></annotations>'
    )
    v = read_boxes(video, "cvat-video")
    assert v.track_id.tolist() == [1] and v.oriented[0, 4] == pytest.approx(30)
    with pytest.raises(InputError, match=r"annotations\.xml: label 'truck' is not in --names"):
        read_labels(p, "cvat-images", names=["car", "bus"])


def test_read_labels_names_classes_by_format(tmp_path: Path) -> None:
    yolo = tmp_path / "a_1.txt"
    yolo.write_text("2 0.5 0.5 0.1 0.2\n")
    assert read_labels(yolo, "yolo", (100, 100), NAMES).labels.tolist() == ["truck"]
    # A training picture's label file is frame 0, whatever its number (read_yolo counts video frames from 1).
    first = tmp_path / "A_frame_0000.txt"
    first.write_text("1 0.5 0.5 0.1 0.2\n")
    assert read_labels(first, "yolo", (100, 100)).frame.tolist() == [0]
    np.testing.assert_allclose(read_labels(first, "yolo", (100, 100)).boxes, [[45, 40, 55, 60]])
    mot = tmp_path / "gt.txt"
    mot.write_text("1,1,0,0,10,10,1,2,1\n")
    assert read_labels(mot, "mot", names=NAMES).labels.tolist() == ["car"]  # MOT classes count from 1
    with pytest.raises(InputError, match=r"a_1\.txt: line 1: class 2 is not in --names \(bus, car\)"):
        read_labels(yolo, "yolo", (100, 100), ["bus", "car"])
    with pytest.raises(InputError, match="unknown label format 'coco'"):
        read_labels(yolo, "coco")


def test_image_label_pairs_in_one_folder_and_in_the_ultralytics_layout(tmp_path: Path) -> None:
    flat = tmp_path / "flat"
    flat.mkdir()
    for name in ("a.jpg", "a.txt", "b.png", "c.jpg", "c.txt", "notes.txt"):
        (flat / name).write_text("")
    assert [(i.name, t.name) for i, t in image_label_pairs(flat)] == [("a.jpg", "a.txt"), ("c.jpg", "c.txt")]
    root = tmp_path / "dataset"
    (root / "images" / "val").mkdir(parents=True)
    (root / "labels" / "val").mkdir(parents=True)
    (root / "images" / "val" / "x.jpg").write_text("")
    (root / "labels" / "val" / "x.txt").write_text("")
    expected = [(root / "images" / "val" / "x.jpg", root / "labels" / "val" / "x.txt")]
    assert image_label_pairs(root) == expected and image_label_pairs(root / "images") == expected
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "a.jpg").write_text("")
    with pytest.raises(InputError, match=r"empty: no labelled images; expected image files with a \.txt label of the same name"):
        image_label_pairs(empty)


# -- metrics and the command -----------------------------------------------------------


def test_self_evaluation_of_a_real_frame_is_perfect(tmp_path: Path) -> None:
    f = str(_real(FRAME_27))
    out = tmp_path / "m.json"
    argv = ["evaluate", "detections", f, "--truth", f, "--truth-format", "yolo-obb", "--format", "yolo-obb",
            "--frame-size", "3840x2160", "--names", "bus,car,truck", "--json", str(out)]
    res = CliRunner().invoke(main, argv)
    assert res.exit_code == 0, res.output
    m = json.loads(out.read_text())
    for table in (m, m["oriented"]):
        assert table["all"]["precision"] == 1.0 and table["all"]["recall"] == 1.0
        assert table["all"]["ap50"] == pytest.approx(1.0) and table["all"]["ap50_95"] == pytest.approx(1.0)
    assert m["confusion"]["counts"] == {"car": {"car": 103}} and m["confusion"]["missed"] == {}
    assert m["heading"]["matched"] == 103 and m["heading"]["share_within"] == 1.0
    assert "oriented IoU >= 0.5" in res.output and "heading within 10°: 100.0 % of 103 matched" in res.output


def test_a_shifted_prediction_lowers_the_oriented_iou_as_computed_by_hand(tmp_path: Path) -> None:
    # A 40 x 20 box turned 30 degrees; the prediction moved 4 px along its long side:
    # overlap 36 x 20 = 720 px², union 800 + 800 - 720 = 880 px², IoU 9/11.
    truth = [300.0, 200.0, 40.0, 20.0, 30.0]
    a = np.radians(30)
    shifted = [300 + 4 * np.cos(a), 200 + 4 * np.sin(a), 40.0, 20.0, 30.0]
    (tmp_path / "gt.txt").write_text(_obb_line(1, truth))
    (tmp_path / "pred.txt").write_text(_obb_line(1, shifted, conf=0.9))
    gt = read_boxes(tmp_path / "gt.txt", "yolo-obb", (1000, 500))
    pred = read_boxes(tmp_path / "pred.txt", "yolo-obb", (1000, 500))
    assert oriented_iou_matrix(pred.oriented, gt.oriented)[0, 0] == pytest.approx(9 / 11, abs=1e-4)
    frames = frames_from_rows(pred, gt)
    assert evaluate_detections(frames, 0.8, iou_kind="oriented")["all"].tp == 1
    assert evaluate_detections(frames, 0.85, iou_kind="oriented")["all"].tp == 0
    out = tmp_path / "m.json"
    base = ["evaluate", "detections", str(tmp_path / "pred.txt"), "--format", "yolo-obb", "--truth", str(tmp_path / "gt.txt"),
            "--truth-format", "yolo-obb", "--frame-size", "1000x500", "--json", str(out)]
    res = CliRunner().invoke(main, [*base, "--iou", "0.85", "--iou-kind", "oriented"])
    assert res.exit_code == 0, res.output
    m = json.loads(out.read_text())
    assert m["oriented"]["all"]["tp"] == 0 and m["confusion"]["missed"] == {"class1": 1}
    assert "axis IoU" not in res.output and "oriented IoU >= 0.85" in res.output


def test_confusion_table_and_heading_errors_match_regardless_of_class() -> None:
    gt = np.array([[0, 0, 40, 20], [100, 0, 140, 20], [300, 300, 340, 320.0]])
    pred = np.array([[0, 0, 40, 20], [101, 0, 141, 20], [600, 600, 640, 620.0]])
    go = np.array([[20, 10, 40, 20, 0], [120, 10, 40, 20, 0], [320, 310, 40, 20, 0.0]])
    po = np.array([[20, 10, 40, 20, 4], [121, 10, 40, 20, -178], [620, 610, 40, 20, 0.0]])
    fb = FrameBoxes(
        pred, np.ones(3), np.array(["car", "van", "car"], object), gt, np.array(["car", "car", "truck"], object),
        np.zeros(3, bool), pred_oriented=po, gt_oriented=go,
    )
    table = confusion_table([fb], 0.5)
    assert table.counts == {"car": {"car": 1, "van": 1}} and table.missed == {"truck": 1} and table.false == {"car": 1}
    err = heading_errors([fb], 0.5)
    np.testing.assert_allclose(np.sort(err), [2.0, 4.0], atol=1e-9)
    s = heading_summary(np.array([2.0, 4.0, 12.0, 45.0]))
    assert s["matched"] == 4 and s["share_within"] == 0.5
    no_oriented = FrameBoxes(pred, np.ones(3), fb.pred_labels, gt, fb.gt_labels, np.zeros(3, bool))
    with pytest.raises(ValueError, match="no oriented boxes"):
        evaluate_detections([no_oriented], iou_kind="oriented")


def test_box_rows_keep_oriented_boxes_aligned_when_sorted() -> None:
    rows = BoxRows.from_lists(
        [2, 0, 1], [-1] * 3, [[0, 0, 1, 1]] * 3, [1, 1, 1], ["a", "b", "c"], "x",
        oriented=[[2, 0, 1, 1, 0], [0, 0, 1, 1, 0], [1, 0, 1, 1, 0]], ignore=[True, False, False],
    )
    assert rows.oriented[:, 0].tolist() == [0, 1, 2] and rows.ignore.tolist() == [False, False, True]
    assert rows.labels.tolist() == ["b", "c", "a"]
