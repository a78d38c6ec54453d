"""Readers of imported detections and tracks: MOT, VisDrone, YOLO, CVAT."""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np
import pytest

from dtdata.errors import InputError
from dtdata.formats.detections import read_boxes


def test_mot_gt_and_det_files(tmp_path: Path) -> None:
    p = tmp_path / "gt.txt"
    p.write_text("1,3,10,20,30,40,1,1,1.0\n2,3,12,20,30,40,1,4,0.8\n1,5,100,100,10,10,0,1,1\n")
    rows = read_boxes(p, "mot")
    assert rows.frame.tolist() == [0, 1] and rows.track_id.tolist() == [3, 3]
    np.testing.assert_allclose(rows.boxes[0], [10, 20, 40, 60])
    assert rows.labels.tolist() == ["car", "bus"]  # dtdata's class ids; conf 0 rows skipped
    d = tmp_path / "det.txt"
    d.write_text("1,-1,10,20,30,40,0.75,-1,-1,-1\n")
    r2 = read_boxes(d, "mot")
    assert r2.track_id.tolist() == [-1] and r2.scores.tolist() == [0.75]


def test_malformed_rows_name_the_line(tmp_path: Path) -> None:
    p = tmp_path / "gt.txt"
    p.write_text("1,3,10,20,30,40,1\n2,3,abc,20,30,40,1\n")
    with pytest.raises(InputError, match=r"gt\.txt: line 2: 'abc' is not a number"):
        read_boxes(p, "mot")
    p.write_text("1,3,10,20\n")
    with pytest.raises(InputError, match=r"line 1: expected at least 6 values"):
        read_boxes(p, "mot")
    p.write_text("0,3,10,20,5,5,1\n")
    with pytest.raises(InputError, match=r"line 1: frame 0 is not a 1-based frame number"):
        read_boxes(p, "mot")


def test_visdrone_categories_become_dataset_classes(tmp_path: Path) -> None:
    p = tmp_path / "uav0000013_00000_v.txt"
    p.write_text(
        "1,1,10,10,20,10,1,4,0,0\n"  # car
        "1,2,40,10,8,8,1,10,0,0\n"  # motor -> motorcycle
        "1,0,0,0,50,50,0,0,0,0\n"  # ignored region: skipped
        "2,3,10,10,20,10,1,7,0,0\n"  # tricycle: skipped
    )
    rows = read_boxes(p, "visdrone")
    assert rows.labels.tolist() == ["car", "motorcycle"]
    p.write_text("1,1,10,10,20,10,1,14,0,0\n")
    with pytest.raises(InputError, match="line 1: category 14 is not a VisDrone category"):
        read_boxes(p, "visdrone")


def test_yolo_per_frame_files(tmp_path: Path) -> None:
    folder = tmp_path / "labels"
    folder.mkdir()
    (folder / "clip_1.txt").write_text("2 0.5 0.5 0.1 0.2 0.9\n")
    (folder / "clip_3.txt").write_text("0 0.25 0.25 0.05 0.05\n")
    rows = read_boxes(folder, "yolo", frame_size=(1000, 500), class_names={0: "car", 2: "bus"})
    assert rows.frame.tolist() == [0, 2]  # Ultralytics numbers video frames from 1
    np.testing.assert_allclose(rows.boxes[0], [450, 200, 550, 300])
    assert rows.labels.tolist() == ["bus", "car"] and rows.scores.tolist() == [0.9, 1.0]
    (folder / "clip_4.txt").write_text("0 1.5 0.25 0.05 0.05\n")
    with pytest.raises(InputError, match=r"clip_4\.txt: line 1: expected cx, cy in \[0, 1\]"):
        read_boxes(folder, "yolo", frame_size=(1000, 500))


CVAT_XML = """<?xml version="1.0" encoding="utf-8"?>
<annotations>
  <version>1.1</version>
  <track id="0" label="car" source="manual">
    <box frame="0" outside="0" occluded="0" keyframe="1" xtl="10" ytl="20" xbr="50" ybr="40" z_order="0"/>
    <box frame="1" outside="0" occluded="0" keyframe="1" xtl="12" ytl="20" xbr="52" ybr="40" z_order="0"/>
    <box frame="2" outside="1" occluded="0" keyframe="1" xtl="14" ytl="20" xbr="54" ybr="40" z_order="0"/>
  </track>
  <track id="1" label="truck" source="manual">
    <box frame="1" outside="0" occluded="0" keyframe="1" xtl="100" ytl="100" xbr="200" ybr="130" z_order="0"/>
  </track>
</annotations>
"""


def test_cvat_video_xml(tmp_path: Path) -> None:
    p = tmp_path / "annotations.xml"
    p.write_text(CVAT_XML)
    rows = read_boxes(p, "cvat-video")
    assert rows.frame.tolist() == [0, 1, 1]  # the outside box ends the track
    assert rows.track_id.tolist() == [1, 1, 2] and rows.labels.tolist() == ["car", "car", "truck"]
    p.write_text(CVAT_XML.replace('xbr="52"', 'xbr="wide"'))
    with pytest.raises(InputError, match=r"track 0 box at frame 1: xbr='wide' is not a number"):
        read_boxes(p, "cvat-video")
    p.write_text("<annotations><track id='0'>")
    with pytest.raises(InputError, match="not well-formed XML"):
        read_boxes(p, "cvat-video")


def test_cvat_mot_zip_and_folder(tmp_path: Path) -> None:
    z = tmp_path / "export.zip"
    with zipfile.ZipFile(z, "w") as f:
        f.writestr("gt/gt.txt", "1,1,10,20,30,40,1,2,1.0\n2,1,11,20,30,40,1,2,1.0\n3,2,0,0,5,5,0,1,1.0\n")
        f.writestr("gt/labels.txt", "car\ntruck\n")
    rows = read_boxes(z, "cvat-mot")
    assert rows.frame.tolist() == [0, 1] and rows.labels.tolist() == ["truck", "truck"]
    folder = tmp_path / "mot"
    (folder / "gt").mkdir(parents=True)
    (folder / "gt" / "gt.txt").write_text("1,1,10,20,30,40,1,3,1.0\n")
    (folder / "gt" / "labels.txt").write_text("car\ntruck\n")
    with pytest.raises(InputError, match=r"line 1: class 3 is not in labels\.txt"):
        read_boxes(folder, "cvat-mot")
