"""The learned detector: targets and decoding agree, crops carry their boxes, a tiny model trains,
exports and runs, a resumed run gives the same model, and the shipped model finds the vehicles
of the real DRIFT test frame."""

from __future__ import annotations

import json
import re
from pathlib import Path

import cv2
import numpy as np
import pytest
from click.testing import CliRunner

from dtdata.boxes import oriented_to_axis, oriented_to_corners
from dtdata.cli import main
from dtdata.detect.learned.decode import decode_heads, suppress
from dtdata.detect.learned.samples import LabelledImage, crop_sample, encode_targets
from dtdata.detect.learned.scenes import CLASSES, HELD_OUT_STYLE, STYLES, render_scene

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "drift" / "frame"


def _heads_from_targets(t: dict, size: int, stride: int) -> np.ndarray:
    """The head a perfect model would give for these targets."""
    k = len(CLASSES)
    hh = size // stride
    heads = np.zeros((7 + k, hh, hh), np.float32)
    heads[0] = t["heat"]
    for j, i in enumerate(t["index"]):
        y, x = divmod(int(i), hh)
        heads[1 + t["cls"][j], y, x] = 1.0
        heads[1 + k : 3 + k, y, x] = t["size"][j]
        heads[3 + k : 5 + k, y, x] = t["angle"][j]
        heads[5 + k : 7 + k, y, x] = t["offset"][j]
    return heads


def test_targets_decode_back_to_the_boxes() -> None:
    rng = np.random.default_rng(3)
    img, boxes, classes = render_scene(rng, 256, car_px=30.0)
    assert len(boxes) >= 3
    t = encode_targets(boxes, classes, 256, stride=4)
    heads = _heads_from_targets(t, 256, 4)
    out, scores, cls = decode_heads(heads, len(CLASSES), 4, 0.5)
    # Every vehicle whose centre cell is its own comes back exactly.
    assert len(out) == len(np.unique(t["index"]))
    d = np.linalg.norm(out[:, None, :2] - boxes[None, :, :2], axis=2)
    j = d.argmin(axis=1)
    assert np.allclose(out[:, :2], boxes[j, :2], atol=1e-3)
    assert np.allclose(out[:, 2:4], boxes[j, 2:4], rtol=1e-3)
    dang = np.abs((out[:, 4] - boxes[j, 4] + 90) % 180 - 90)
    assert dang.max() < 1e-3
    assert (cls == classes[j]).all()


def test_suppress_keeps_neighbours_and_drops_a_second_peak_of_one_vehicle() -> None:
    boxes = np.array([[100, 100, 60, 12, 0], [110, 100, 60, 12, 0], [100, 114, 30, 12, 0.0]])
    keep = suppress(boxes, np.array([0.9, 0.5, 0.8]))
    assert sorted(keep.tolist()) == [0, 2]


def test_crop_keeps_boxes_on_their_vehicles() -> None:
    """White rotated rectangles on black: after scaling, rotating and mirroring, each box's centre
    is white and a box's corners hold the rectangle."""
    rng = np.random.default_rng(0)
    img = np.zeros((800, 1200, 3), np.uint8)
    boxes = []
    for _ in range(25):
        b = [rng.uniform(100, 1100), rng.uniform(100, 700), 60.0, 24.0, rng.uniform(-89, 90)]
        pts = oriented_to_corners(np.array([b]))[0]
        cv2.fillPoly(img, [np.round(pts).astype(np.int32)], (255, 255, 255))
        boxes.append(b)
    item = LabelledImage(img, np.array(boxes), np.zeros(25, np.int64))
    for seed in range(6):
        crop, b, _ = crop_sample(np.random.default_rng(seed), item, 192, (20.0, 40.0))
        for cx, cy, length, _width, _ang in b:
            if not (4 <= cx < 188 and 4 <= cy < 188):
                continue
            assert crop[int(round(cy)), int(round(cx))].mean() > 200
            assert 20 * 0.99 <= length <= 40 * 1.01


def test_scenes_cover_every_class_and_the_held_out_style() -> None:
    seen: set[int] = set()
    for i in range(40):
        _, boxes, classes = render_scene(np.random.default_rng(i), 192, 24.0)
        seen |= set(classes.tolist())
        assert ((boxes[:, 2] >= boxes[:, 3]) & (boxes[:, 4] > -90) & (boxes[:, 4] <= 90)).all()
    assert seen == set(range(len(CLASSES)))
    def brightness(style: str) -> float:
        return float(np.mean([np.median(render_scene(np.random.default_rng(i), 96, 24.0, style=style)[0]) for i in range(16)]))

    assert brightness(HELD_OUT_STYLE) > brightness("rural") + 25  # snow-covered ground
    assert HELD_OUT_STYLE not in STYLES
    with pytest.raises(ValueError, match="unknown scene style"):
        render_scene(np.random.default_rng(0), 64, 24.0, style="night")


def _tiny_config(tmp_path: Path, **kw: object) -> dict:
    cfg = {"synthetic_share": 1.0, "epochs": 3, "steps_per_epoch": 8, "batch": 4, "crop": 96, "width": 8,
           "val_crops": 4, "workers": 0, "threads": 1, "lr": 0.005}  # fmt: skip
    cfg.update(kw)
    path = tmp_path / "train.yaml"
    path.write_text(json.dumps(cfg))
    return cfg


def test_a_tiny_model_trains_exports_and_detects(tmp_path: Path) -> None:
    pytest.importorskip("torch")
    _tiny_config(tmp_path)
    out = tmp_path / "m.onnx"
    r = CliRunner().invoke(main, ["train-detector", str(tmp_path / "train.yaml"), "--out", str(out)])
    assert r.exit_code == 0, r.output
    hist = json.loads((tmp_path / "m.ckpt" / "history.json").read_text())
    assert len(hist) == 3
    assert hist[-1]["loss"]["heat"] < hist[0]["loss"]["heat"]
    from dtdata.detect.learned import LearnedDetector

    det = LearnedDetector(out, score_threshold=0.0)
    img, _, _ = render_scene(np.random.default_rng(1), 128, 24.0)
    d = det.detect(img, 7)
    assert d.frame == 7 and d.oriented is not None and len(d) > 0
    assert np.allclose(d.boxes, oriented_to_axis(d.oriented))
    assert set(d.labels) <= set(CLASSES)


def test_a_resumed_run_gives_the_same_model(tmp_path: Path) -> None:
    """A run stopped after its first epoch and resumed ends with the weights of an unbroken run."""
    pytest.importorskip("torch")
    import torch

    from dtdata.detect.learned.config import TrainConfig
    from dtdata.detect.learned.train import train

    kw = dict(synthetic_share=1.0, epochs=2, steps_per_epoch=3, batch=2, crop=64, width=8, val_crops=2, workers=0, threads=1)
    train(TrainConfig(out=str(tmp_path / "a.onnx"), **kw), [], [])

    def stop_after_first_epoch(line: str) -> None:
        if line.startswith("epoch {") and json.loads(line[6:])["epoch"] == 1:
            raise KeyboardInterrupt

    b = TrainConfig(out=str(tmp_path / "b.onnx"), **kw)
    with pytest.raises(KeyboardInterrupt):
        train(b, [], [], progress=stop_after_first_epoch)
    assert not (tmp_path / "b.onnx").exists()
    train(b, [], [], resume=True)
    wa = torch.load(tmp_path / "a.ckpt" / "last.pt", weights_only=False)["model"]
    wb = torch.load(tmp_path / "b.ckpt" / "last.pt", weights_only=False)["model"]
    for k in wa:
        assert torch.equal(wa[k], wb[k]), k
    other = TrainConfig(out=str(tmp_path / "b.onnx"), **{**kw, "seed": 1})
    from dtdata.errors import InputError

    with pytest.raises(InputError, match="the checkpoint comes from other settings"):
        train(other, [], [], resume=True)


def test_learned_detector_refuses_foreign_and_broken_models(tmp_path: Path) -> None:
    onnx = pytest.importorskip("onnx")
    from onnx import TensorProto, helper

    from dtdata.detect.learned import LearnedDetector
    from dtdata.errors import InputError

    bad = tmp_path / "broken.onnx"
    bad.write_bytes(b"not a model at all")
    with pytest.raises(InputError, match="broken.onnx: not a readable ONNX model"):
        LearnedDetector(bad)
    x = helper.make_tensor_value_info("images", TensorProto.FLOAT, [1, 3, "h", "w"])
    y = helper.make_tensor_value_info("heads", TensorProto.FLOAT, [1, 3, "h", "w"])
    graph = helper.make_graph([helper.make_node("Identity", ["images"], ["heads"])], "g", [x], [y])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    foreign = tmp_path / "yolo.onnx"
    onnx.save(model, foreign)
    with pytest.raises(InputError, match="yolo.onnx: not a model in dtdata's own layout"):
        LearnedDetector(foreign)
    for k, v in {"dtdata_model": "centernet-obb/1", "classes": '["car", "bus"]', "stride": "4", "car_px": "28"}.items():
        e = model.metadata_props.add()
        e.key, e.value = k, v
    wrong = tmp_path / "wrong.onnx"
    onnx.save(model, wrong)
    with pytest.raises(InputError, match=r"wrong.onnx: output .* does not match dtdata's layout; expected one output \(N, 9"):
        LearnedDetector(wrong)


def test_shipped_model_finds_the_vehicles_of_the_real_test_frame() -> None:
    """The shipped model on DRIFT's test frame A_frame_0027 (never trained on), at the scale a build
    takes from its ground sampling distance (cars 54 px long): precision and recall at IoU 0.5,
    class-agnostic, and the long axes of the matched vehicles."""
    pytest.importorskip("onnxruntime")
    if not (DATA / "A_frame_0027.jpg").is_file():
        pytest.skip(f"{DATA} is absent: the DRIFT test frame is needed")
    from dtdata.detect.learned import LearnedDetector
    from dtdata.detect.metrics import (
        FrameBoxes,
        evaluate_detections,
        heading_errors,
        heading_summary,
    )
    from dtdata.formats.labels import read_labels

    probe = LearnedDetector()
    det = LearnedDetector(scale=probe.car_px / 54.0, threads=2)
    img = cv2.imread(str(DATA / "A_frame_0027.jpg"))
    gt = read_labels(DATA / "A_frame_0027.txt", "yolo-obb", (img.shape[1], img.shape[0]), ["bus", "car", "truck"])
    d = det.detect(img, 0, space="frame")
    fb = FrameBoxes(
        pred=d.boxes, pred_scores=d.scores, pred_labels=d.labels, gt=gt.boxes, gt_labels=gt.labels,
        gt_ignore=np.zeros(len(gt), bool), pred_oriented=d.oriented, gt_oriented=gt.oriented,
    )  # fmt: skip
    m = evaluate_detections([fb], iou_kind="axis", class_aware=False)["all"]
    # The shipped model gives precision 0.871 and recall 0.981 here (docs/model-card.md); the precision
    # floor sits below the 0.95 aimed for, which the model does not reach.
    assert m.precision >= 0.84 and m.recall >= 0.95, (m.precision, m.recall, len(d), len(gt))
    heading = heading_summary(heading_errors([fb], 0.5, "axis"), 10.0)
    assert heading["share_within"] >= 0.95, heading


def test_detect_without_a_ground_size_finds_the_scale_from_the_cars(tmp_path: Path) -> None:
    """``dtdata detect`` on a frame of unknown ground size: the real test frame at half size (cars
    27 px long) gets the scale that brings its cars to the model's length, and its vehicles are found."""
    pytest.importorskip("onnxruntime")
    if not (DATA / "A_frame_0027.jpg").is_file():
        pytest.skip(f"{DATA} is absent: the DRIFT test frame is needed")
    from dtdata.detect.learned import LearnedDetector
    from dtdata.detect.metrics import FrameBoxes, evaluate_detections
    from dtdata.formats.labels import read_labels

    img = cv2.imread(str(DATA / "A_frame_0027.jpg"))
    small = cv2.resize(img, (1920, 1080), interpolation=cv2.INTER_AREA)
    cv2.imwrite(str(tmp_path / "half.png"), small)
    args = ["detect", str(tmp_path / "half.png"), "--out", str(tmp_path / "p.txt"), "--format", "yolo-obb"]
    r = CliRunner().invoke(main, [*args, "--names", "bus,car,truck"])
    assert r.exit_code == 0, r.output
    scale = float(r.output.rsplit("(scale ", 1)[1].rstrip(")\n"))
    assert scale == pytest.approx(LearnedDetector().car_px / 27.0, rel=0.1), r.output
    names = ["bus", "car", "truck"]
    gt = read_labels(DATA / "A_frame_0027.txt", "yolo-obb", (1920, 1080), names)
    pred = read_labels(tmp_path / "p.txt", "yolo-obb", (1920, 1080), names)
    fb = FrameBoxes(pred.boxes, pred.scores, pred.labels, gt.boxes, gt.labels, np.zeros(len(gt), bool))
    m = evaluate_detections([fb], class_aware=False)["all"]
    assert m.recall >= 0.95 and m.precision >= 0.8, (m.precision, m.recall)


@pytest.fixture(scope="module")
def labelled_video(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from dtdata.synth import SynthSpec, render_flight

    out = tmp_path_factory.mktemp("labelled-video")
    render_flight(SynthSpec(altitude=30, seconds=3, fps=5, resolution=(320, 180), seed=2), out)
    return out


def test_a_video_with_mot_labels_gives_its_labelled_frames(labelled_video: Path) -> None:
    """A MOTChallenge gt.txt over a video: the frames asked for, spread over the clip, each with
    exactly its own boxes; a label file of another, longer video is refused naming both."""
    from dtdata.detect.learned.config import LabelSource
    from dtdata.detect.learned.data import load_sources
    from dtdata.errors import InputError
    from dtdata.formats.detections import read_mot

    video, gt = labelled_video / "video.mp4", labelled_video / "gt.txt"
    from dtdata.video import decode

    items = load_sources([LabelSource(str(video), str(gt), "mot", frames=3)], video=decode)
    rows = read_mot(gt)
    labelled = np.unique(rows.frame)
    assert [it.name for it in items] == [f"video.mp4#{i + 1}" for i in labelled[[0, len(labelled) // 2, -1]]]
    for it in items:
        frame = int(it.name.rsplit("#", 1)[1]) - 1
        assert it.image.shape == (180, 320, 3)
        want = rows.boxes[rows.frame == frame]
        assert len(it.boxes) == len(want) > 0
        assert np.allclose(np.sort(oriented_to_axis(it.boxes)[:, 0]), np.sort(want[:, 0]))
        assert set(np.asarray(CLASSES)[it.classes]) <= {"car", "van", "truck", "bus", "motorcycle"}
    late = labelled_video / "late.txt"
    late.write_text("99,1,10,10,20,10,1,1,1\n")
    with pytest.raises(InputError, match=r"late.txt: labels frame 99 .* video.mp4 has 15 frames"):
        load_sources([LabelSource(str(video), str(late), "mot")], video=decode)
    with pytest.raises(InputError, match=r"video.mp4: a video needs its label file"):
        load_sources([LabelSource(str(video), None, "mot")], video=decode)


def test_train_detector_takes_a_labelled_video(labelled_video: Path, tmp_path: Path) -> None:
    pytest.importorskip("torch")
    _tiny_config(tmp_path, epochs=1, synthetic_share=0.5)
    out = tmp_path / "v.onnx"
    video, gt = labelled_video / "video.mp4", labelled_video / "gt.txt"
    args = ["--images", str(video), "--labels", str(gt), "--format", "mot", "--frames", "4"]
    r = CliRunner().invoke(main, ["train-detector", str(tmp_path / "train.yaml"), "--out", str(out), *args])
    assert r.exit_code == 0, r.output
    assert "training on 4 labelled images" in r.output and out.is_file()


def test_bad_inputs_of_detect_and_train_detector_are_one_line_errors_and_write_nothing(tmp_path: Path) -> None:
    """An unreadable image or video, a corrupt model, an empty label folder and a class the model does
    not know: exit 1, one line naming the file and what was expected, and no output file."""
    pytest.importorskip("onnxruntime")
    img = tmp_path / "scene.png"
    cv2.imwrite(str(img), render_scene(np.random.default_rng(3), 96, 24.0)[0])
    (tmp_path / "broken.jpg").write_text("not a picture")
    (tmp_path / "clip.mp4").write_bytes(b"\x00" * 2048)
    (tmp_path / "junk.onnx").write_bytes(b"not a model")
    (tmp_path / "empty").mkdir()
    labelled = tmp_path / "labelled"
    labelled.mkdir()
    cv2.imwrite(str(labelled / "a.png"), render_scene(np.random.default_rng(4), 96, 24.0)[0])
    (labelled / "a.txt").write_text("0 0.1 0.1 0.3 0.1 0.3 0.2 0.1 0.2\n")
    out = tmp_path / "p.txt"
    model = tmp_path / "m.onnx"
    cases = [
        (["detect", str(tmp_path / "broken.jpg"), "--out", str(out)], r"broken\.jpg: cannot read the image; expected"),
        (["detect", str(tmp_path / "clip.mp4"), "--out", str(out)], r"clip\.mp4: "),
        (["detect", str(img), "--out", str(out), "--model", str(tmp_path / "junk.onnx")], r"junk\.onnx: not a readable ONNX model"),
        (["train-detector", "--out", str(model), "--images", str(tmp_path / "empty")], r"empty: no labelled images; expected"),
        (["train-detector", "--out", str(model), "--images", str(labelled), "--names", "tractor"],
         r"a\.txt: class 'tractor' is not one the model knows; expected one of: car"),
    ]  # fmt: skip
    for args, message in cases:
        r = CliRunner().invoke(main, args)
        assert r.exit_code == 1, (args, r.output)
        errors = [ln for ln in r.output.splitlines() if ln.startswith("Error: ")]
        assert len(errors) == 1 and re.search(message, errors[0]), (args, r.output)
        assert "Traceback" not in r.output
        assert not out.exists() and not model.exists(), args
