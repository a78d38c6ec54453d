"""The ONNX YOLO detector, checked exactly with tiny graphs that emit known boxes."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

onnx = pytest.importorskip("onnx")
pytest.importorskip("onnxruntime")

from onnx import TensorProto, helper  # noqa: E402

from dtdata.detect.onnx import OnnxDetector, letterbox, nms, tiles  # noqa: E402
from dtdata.errors import InputError, MissingDependencyError, RecipeError  # noqa: E402
from dtdata.stages.detection import make_detector  # noqa: E402

NAMES = "{0: 'pedestrian', 1: 'car', 2: 'tricycle', 3: 'bus'}"


def make_model(
    path: Path,
    head: np.ndarray,
    size: tuple[int, int] = (320, 320),
    names: str | None = NAMES,
    task: str | None = "detect",
) -> Path:
    """An ONNX model whose output is ``head`` whatever the image (it still reads the image)."""
    w, h = size
    x = helper.make_tensor_value_info("images", TensorProto.FLOAT, [1, 3, h, w])
    y = helper.make_tensor_value_info("output0", TensorProto.FLOAT, list(head.shape))
    const = helper.make_tensor("head", TensorProto.FLOAT, head.shape, head.astype(np.float32).ravel())
    zero = helper.make_tensor("zero", TensorProto.FLOAT, [], [0.0])
    nodes = [
        helper.make_node("Constant", [], ["c"], value=const),
        helper.make_node("Constant", [], ["z"], value=zero),
        helper.make_node("ReduceSum", ["images"], ["s"], keepdims=0),
        helper.make_node("Mul", ["s", "z"], ["s0"]),
        helper.make_node("Add", ["c", "s0"], ["output0"]),
    ]
    graph = helper.make_graph(nodes, "yolo-stub", [x], [y])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)])
    model.ir_version = 8
    meta = {}
    if names is not None:
        meta["names"] = names
    if task is not None:
        meta["task"] = task
    for k, v in meta.items():
        p = model.metadata_props.add()
        p.key, p.value = k, v
    onnx.save(model, path)
    return path


def head_of(rows: list[tuple[float, float, float, float, int, float]], nc: int = 4, n: int = 8) -> np.ndarray:
    """A (1, 4 + nc, n) head with one anchor per row ``cx, cy, w, h, class, score``."""
    out = np.zeros((1, 4 + nc, n), np.float32)
    for k, (cx, cy, w, h, c, s) in enumerate(rows):
        out[0, :4, k] = (cx, cy, w, h)
        out[0, 4 + c, k] = s
    return out


def test_letterbox_and_decode_map_boxes_back_to_frame_pixels(tmp_path: Path) -> None:
    # A 640x360 frame in a 320x320 input: scale 0.5, 70 px of padding on top.
    head = head_of([(160, 160, 20, 10, 1, 0.9)])
    det = OnnxDetector(make_model(tmp_path / "m.onnx", head), tile_size=0)
    d = det.detect(np.zeros((360, 640, 3), np.uint8), index=5)
    assert d.frame == 5 and len(d) == 1
    # Pixel centres at integers: YOLO's box edges, which span the picture as [0, width], less half a pixel.
    np.testing.assert_allclose(d.boxes[0], np.array([300, 170, 340, 190]) - 0.5)
    assert d.labels.tolist() == ["car"] and d.scores[0] == pytest.approx(0.9)


def test_letterbox_pads_centred() -> None:
    img, r, pad = letterbox(np.full((100, 200, 3), 7, np.uint8), (100, 100))
    assert r == 0.5 and pad == (0.0, 25.0)
    assert img[0, 0, 0] == 114 and img[50, 50, 0] == 7


def test_class_aware_nms_and_default_class_map(tmp_path: Path) -> None:
    head = head_of(
        [
            (100, 100, 40, 40, 1, 0.9),  # car
            (102, 101, 40, 40, 1, 0.8),  # the same car again: suppressed
            (101, 100, 40, 40, 3, 0.7),  # a bus in the same place: another class, kept
            (200, 200, 30, 30, 0, 0.6),  # pedestrian -> person
            (250, 250, 30, 30, 2, 0.95),  # tricycle: not a dataset class, dropped
            (50, 250, 30, 30, 1, 0.1),  # below the score threshold
        ]
    )
    det = OnnxDetector(make_model(tmp_path / "m.onnx", head, size=(320, 320)), tile_size=0)
    d = det.detect(np.zeros((320, 320, 3), np.uint8), index=0)
    assert d.labels.tolist() == ["car", "bus", "person"]
    np.testing.assert_allclose(d.boxes[0] + 0.5, [80, 80, 120, 120])


def test_class_map_from_recipe_and_unknown_classes(tmp_path: Path) -> None:
    head = head_of([(100, 100, 40, 40, 2, 0.9), (200, 100, 40, 40, 1, 0.9)])
    path = make_model(tmp_path / "m.onnx", head)
    d = OnnxDetector(path, class_map={"tricycle": "motorcycle", "car": None}, tile_size=0).detect(
        np.zeros((320, 320, 3), np.uint8), 0
    )
    assert d.labels.tolist() == ["motorcycle"]
    with pytest.raises(RecipeError, match=r"class_map\.lorry: the model has no class 'lorry'"):
        OnnxDetector(path, class_map={"lorry": "truck"})
    with pytest.raises(RecipeError, match=r"class_map\.car: unknown dataset class 'sedan'"):
        OnnxDetector(path, class_map={"car": "sedan"})


def test_tiles_cover_the_frame_with_overlap() -> None:
    t = tiles(3840, 2160, 640, 0.2)
    assert t[0] == (0, 0, 640, 640) and t[-1] == (3200, 1520, 3840, 2160)
    xs = sorted({a[0] for a in t})
    assert all(b - a <= 640 * 0.8 for a, b in zip(xs, xs[1:], strict=False))


def test_sliced_inference_shifts_and_merges(tmp_path: Path) -> None:
    # Every 500x500 tile shows a car at (100, 100) and a piece of one at its right edge.
    head = head_of([(100, 100, 20, 20, 1, 0.9), (490, 300, 20, 20, 1, 0.8)])
    det = OnnxDetector(make_model(tmp_path / "m.onnx", head, size=(500, 500)), tile_size=500, tile_overlap=0.2)
    d = det.detect(np.zeros((500, 1000, 3), np.uint8), 0)
    yolo = d.boxes + 0.5  # YOLO's own convention
    whole = sorted(b[0] for b in yolo if b[1] == 90)
    assert whole == [90, 340, 590]  # tiles start at x = 0, 250, 500
    # The edge pieces at x = 480..500 and 730..750 lie inside no whole box; the
    # last tile's box at 980..1000 touches the frame edge, not a tile edge.
    pieces = sorted(b[0] for b in yolo if b[1] == 290)
    assert pieces == [480, 730, 980]


def test_tile_piece_inside_a_whole_box_is_dropped(tmp_path: Path) -> None:
    # Tile 0 sees a car cut by its right edge; tile 1 (from x = 250) sees it whole.
    head = head_of([(495, 100, 10, 20, 1, 0.95), (245, 100, 40, 20, 1, 0.9)])
    det = OnnxDetector(make_model(tmp_path / "m.onnx", head, size=(500, 500)), tile_size=500, tile_overlap=0.2)
    d = det.detect(np.zeros((500, 750, 3), np.uint8), 0)
    boxes = sorted((d.boxes + 0.5).tolist())  # YOLO's own convention
    # Tile 0: whole box 225..265 and a piece 490..500 that lies in tile 1's whole box 475..515.
    assert [490.0, 90.0, 500.0, 110.0] not in boxes
    assert [475.0, 90.0, 515.0, 110.0] in boxes


def test_corrupt_file_is_a_clear_error(tmp_path: Path) -> None:
    bad = tmp_path / "bad.onnx"
    bad.write_bytes(b"this is not a model")
    with pytest.raises(InputError, match=r"bad\.onnx: not a readable ONNX model"):
        OnnxDetector(bad)
    with pytest.raises(InputError, match="not found"):
        OnnxDetector(tmp_path / "missing.onnx")


def test_unknown_head_shape_is_refused(tmp_path: Path) -> None:
    end2end = np.zeros((1, 300, 6), np.float32)  # boxes after NMS: not a raw YOLO head
    with pytest.raises(InputError, match=r"300 channels.*YOLOv8/YOLO11 detection head"):
        OnnxDetector(make_model(tmp_path / "e2e.onnx", end2end))
    seg = head_of([(1, 1, 1, 1, 0, 0.5)])
    with pytest.raises(InputError, match="task is 'segment'"):
        OnnxDetector(make_model(tmp_path / "seg.onnx", seg, task="segment"))


def test_missing_onnxruntime_says_how_to_install(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = make_model(tmp_path / "m.onnx", head_of([]))
    monkeypatch.setitem(sys.modules, "onnxruntime", None)
    with pytest.raises(MissingDependencyError, match=r"pip install 'dtdata\[onnx\]'"):
        OnnxDetector(path)


def test_nms_keeps_best_first() -> None:
    b = np.array([[0, 0, 10, 10], [0, 0, 10, 11], [20, 20, 30, 30.0]])
    assert nms(b, np.array([0.5, 0.9, 0.4]), np.zeros(3, int), 0.5).tolist() == [1, 2]


def test_recipe_errors_name_the_field(tmp_path: Path) -> None:
    import yaml

    from dtdata.recipe import load_recipe
    from tests.conftest import square_gcps

    recipe = {
        "dataset": {"name": "t", "output": "out"},
        "flights": [
            {"id": "f1", "video": "clip.mp4", "altitude": 50, "view": "top-down", "gcps": square_gcps(), "detector": {"name": "onnx"}}
        ],
    }
    path = tmp_path / "r.yaml"
    path.write_text(yaml.safe_dump(recipe))
    with pytest.raises(RecipeError, match=r"flights\[0\]\.detector\.model: required for the onnx detector"):
        load_recipe(path)
    make_model(tmp_path / "m.onnx", head_of([]))
    recipe["flights"][0]["detector"] = {"name": "onnx", "model": "m.onnx", "class_map": {"lorry": "truck"}}
    path.write_text(yaml.safe_dump(recipe))
    flight = load_recipe(path).flights[0]
    assert flight.settings.detector.model == str(tmp_path / "m.onnx")

    with pytest.raises(RecipeError, match=r"flights\[0\]\.detector\.class_map\.lorry: the model has no class"):
        make_detector(flight, None, None, None, None)  # type: ignore[arg-type]


def test_import_dtdata_does_not_load_onnxruntime() -> None:
    import subprocess

    code = "import sys, dtdata, dtdata.pipeline, dtdata.detect.onnx; print('onnxruntime' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
