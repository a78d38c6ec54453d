"""The trackers: shared life cycle, what each one adds, errors a user sees."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from filterpy.kalman import KalmanFilter

from dtdata.errors import InputError, RecipeError
from dtdata.track import make_tracker
from dtdata.track.appearance import ColorTexture
from dtdata.track.kalman import KalmanBank, box_filter, noise, to_z
from dtdata.types import Detections

NAMES = ["sort", "bytetrack", "deepsort", "ocsort"]


def _dets(f: int, boxes: list, scores: list | None = None) -> Detections:
    b = np.array(boxes, float).reshape(-1, 4)
    s = np.ones(len(b)) if scores is None else np.array(scores, float)
    return Detections(f, b, s, space="reference")


def test_batched_kalman_equals_filterpy() -> None:
    rng = np.random.default_rng(0)
    starts = rng.uniform(0, 500, (5, 2))
    boxes0 = np.concatenate([starts, starts + rng.uniform(10, 60, (5, 2))], 1)
    bank = KalmanBank()
    bank.add(boxes0)
    ref: list[KalmanFilter] = [box_filter(b) for b in boxes0]
    for step in range(12):
        bank.predict()
        for kf in ref:
            q, _ = noise(kf.x.T)
            kf.predict(Q=np.diag(q[0]))
        idx = np.array([i for i in range(5) if (i + step) % 3])  # some tracks miss some frames
        z = boxes0[idx] + 4.0 * (step + 1) + rng.normal(0, 0.5, (len(idx), 4))
        bank.update(idx, z)
        for i, zi in zip(idx, z, strict=True):
            _, r = noise(ref[i].x.T)
            ref[i].update(to_z(zi)[0], R=np.diag(r[0]))
    np.testing.assert_allclose(bank.x, np.stack([kf.x[:, 0] for kf in ref]), rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(bank.P, np.stack([kf.P for kf in ref]), rtol=1e-9, atol=1e-9)


def _two_vehicles(n: int, gap: frozenset[int] = frozenset()) -> list[Detections]:
    out = []
    for f in range(n):
        boxes = [] if f in gap else [[10 + 8 * f, 100, 60 + 8 * f, 125]]
        boxes.append([400, 50 + 6 * f, 420, 90 + 6 * f])
        out.append(_dets(f, boxes))
    return out


@pytest.mark.parametrize("name", NAMES)
def test_every_tracker_keeps_ids_and_restarts_them(name: str) -> None:
    for _ in range(2):  # a new instance starts its ids at 1 again
        tracker = make_tracker(name, {"max_age": 5})
        rows = [r for d in _two_vehicles(30, frozenset({12, 13, 14})) for r in tracker.update(d)]
        assert {r[1] for r in rows} == {1, 2}
        assert len(rows) == 57  # 30 + 27 rows, tentative rows included once confirmed


def test_unknown_tracker_lists_the_available_ones() -> None:
    with pytest.raises(RecipeError, match="unknown tracker 'kcf'; available: bytetrack, deepsort, ocsort, sort"):
        make_tracker("kcf")


def test_recipe_refuses_unknown_tracker() -> None:
    from dtdata.recipe import parse_recipe

    data = {"dataset": {"name": "x"}, "flights": [{"id": "a", "synthetic": {}, "tracker": {"name": "kcf"}}]}
    with pytest.raises(RecipeError, match=r"flights\[0\]\.tracker\.name: unknown tracker 'kcf'; available: "):
        parse_recipe(data)


def test_bytetrack_low_score_boxes_continue_but_never_start_tracks() -> None:
    def run(tracker):
        rows = []
        for f in range(30):
            weak = 10 <= f < 20
            boxes = [[10 + 8 * f, 100, 60 + 8 * f, 125]]
            scores = [0.3 if weak else 0.9]
            if f >= 5:
                boxes.append([300, 300, 330, 320])  # clutter: low score only
                scores.append(0.3)
            rows += tracker.update(_dets(f, boxes, scores))
        return rows

    rows = run(make_tracker("bytetrack", {"high_score": 0.5, "second_iou_threshold": 0.3}))
    assert {r[1] for r in rows} == {1}
    assert len(rows) == 30  # the weak boxes kept the vehicle's track
    # Without the second pass the weak frames break the track.
    rows = run(make_tracker("bytetrack", {"high_score": 0.5, "low_score": 0.5, "max_age": 3}))
    assert len({r[1] for r in rows}) == 2 and len(rows) == 20


def test_ocsort_recovers_a_vehicle_that_stopped_while_hidden() -> None:
    def run(name: str) -> set[int]:
        tracker = make_tracker(name, {"iou_threshold": 0.3, "max_age": 15})
        ids = set()
        for f in range(40):
            x = 10 + 6 * min(f, 10)  # moves, stops at frame 10 behind an occluder
            boxes = [] if 10 <= f < 18 else [[x, 100, x + 40, 120]]
            ids |= {r[1] for r in tracker.update(_dets(f, boxes))}
        return ids

    assert run("ocsort") == {1}
    assert run("sort") == {1, 2}  # the coasting prediction ran away


def _paint(boxes: list, colours: list) -> np.ndarray:
    img = np.full((240, 640, 3), 90, np.uint8)
    for b, c in zip(boxes, colours, strict=True):
        cv2.rectangle(img, (int(b[0]), int(b[1])), (int(b[2]) - 1, int(b[3]) - 1), c, -1)
        cv2.line(img, (int(b[0]) + 3, int(b[1]) + 4), (int(b[2]) - 4, int(b[1]) + 4), (20, 20, 20), 2)
    return img


def test_appearance_descriptor_separates_colours() -> None:
    box = [[100, 100, 140, 120]]
    red, red2, blue = (_paint(box, [c]) for c in [(0, 0, 200), (10, 10, 210), (200, 60, 0)])
    d = ColorTexture()
    a, b, c = d(red, np.array(box, float)), d(red2, np.array(box, float)), d(blue, np.array(box, float))
    assert 1 - (a @ b.T).item() < 0.05 < 0.3 < 1 - (a @ c.T).item()


def test_deepsort_does_not_hand_a_track_to_a_different_vehicle() -> None:
    """A red car leaves at frame 15; a blue one appears where the red one was heading."""

    def run(name: str) -> list[int]:
        tracker = make_tracker(name, {"max_age": 10})
        ids = []
        for f in range(30):
            x = 10 + 8 * f
            box = [x, 100, x + 40, 120]
            colour = (0, 0, 200) if f < 15 else (200, 60, 0)
            if 15 <= f < 17:
                rows = tracker.update(_dets(f, []), image=_paint([], []))
            else:
                rows = tracker.update(_dets(f, [box]), image=_paint([box], [colour]))
            ids += [r[1] for r in rows]
        return ids

    assert set(run("deepsort")) == {1, 2}
    assert set(run("sort")) == {1}


def test_ground_gate_in_metres() -> None:
    def to_ground(p: np.ndarray) -> np.ndarray:
        return np.asarray(p) * 0.1  # 0.1 m per pixel

    def ids(gate: float) -> set[int]:
        tracker = make_tracker("sort", {"gate_m": gate, "min_hits": 1, "merge_fragments": False}, to_ground=to_ground)
        return {r[1] for f in range(10) for r in tracker.update(_dets(f, [[8 * f, 0, 8 * f + 50, 20]]))}

    assert ids(2.0) == {1}  # 0.8 m per frame passes a 2 m gate
    assert len(ids(0.5)) == 10  # but not a 0.5 m gate: a new track every frame


def _onnx_model(path: Path, input_shape: list, out_dim: int = 8) -> Path:
    onnx = pytest.importorskip("onnx")
    from onnx import TensorProto, helper, numpy_helper

    feat = int(np.prod(input_shape[1:]))
    w = numpy_helper.from_array(np.random.default_rng(0).normal(size=(feat, out_dim)).astype(np.float32), "w")
    shape = helper.make_tensor("shape", TensorProto.INT64, [2], [-1, feat])
    nodes = [
        helper.make_node("Reshape", ["x", "shape"], ["flat"]),
        helper.make_node("MatMul", ["flat", "w"], ["y"]),
    ]
    graph = helper.make_graph(
        nodes,
        "reid",
        [helper.make_tensor_value_info("x", TensorProto.FLOAT, input_shape)],
        [helper.make_tensor_value_info("y", TensorProto.FLOAT, [input_shape[0], out_dim])],
        initializer=[w, shape],
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)])
    model.ir_version = 8
    onnx.save(model, path)
    return path


def test_onnx_reid_model(tmp_path: Path) -> None:
    pytest.importorskip("onnxruntime")
    model = _onnx_model(tmp_path / "reid.onnx", ["N", 3, 16, 8])
    tracker = make_tracker("deepsort", {"reid_model": str(model)})
    img = _paint([[100, 100, 140, 120]], [(0, 0, 200)])
    emb = tracker.describe(img, np.array([[100, 100, 140, 120], [10, 10, 30, 40]], float))
    assert emb.shape == (2, 8)
    np.testing.assert_allclose(np.linalg.norm(emb, axis=1), 1.0)
    rows = [r for f in range(5) for r in tracker.update(_dets(f, [[100 + 2 * f, 100, 140 + 2 * f, 120]]), image=img)]
    assert {r[1] for r in rows} == {1}


def test_onnx_reid_model_with_wrong_input_shape(tmp_path: Path) -> None:
    pytest.importorskip("onnxruntime")
    model = _onnx_model(tmp_path / "flat.onnx", ["N", 384])
    with pytest.raises(InputError, match=r"flat\.onnx: re-id model input 'x' has shape \['N', 384\]; expected \[N, 3, H, W\]"):
        make_tracker("deepsort", {"reid_model": str(model)})
    with pytest.raises(InputError, match="re-id model file not found"):
        make_tracker("deepsort", {"reid_model": str(tmp_path / "missing.onnx")})


@pytest.mark.parametrize("blob", [None, [4, 4]])
def test_pieces_inside_a_track_are_merged_unless_the_detector_cut_them_apart(blob: list | None) -> None:
    tracker = make_tracker("sort", {"min_hits": 1})
    for f in range(5):
        tracker.update(_dets(f, [[100, 100, 200, 150]]))
    # Two pieces of the tracked box: a roof split from its windows (no blob
    # ids), or two vehicles that the detector cut apart from one blob.
    pieces = Detections(5, np.array([[100, 100, 150, 150], [150, 100, 200, 150.0]]), np.ones(2), space="reference", blob=blob)
    rows = tracker.update(pieces)
    assert len(rows) == 1
    if blob is None:
        np.testing.assert_allclose(rows[0][2], [100, 100, 200, 150])
    else:
        assert rows[0][2][2] - rows[0][2][0] == pytest.approx(50)
