"""YOLO detectors exported by Ultralytics to ONNX, run with onnxruntime.

Supports the detection head of YOLOv8 and YOLO11 (``model.export(format=
"onnx")``): one output of shape ``(1, 4 + nc, N)`` holding, per anchor,
the box centre, width and height in input pixels and ``nc`` class scores.
Frames are letterboxed to the model input (aspect kept, grey padding,
centred), decoded, filtered by score and reduced with class-aware NMS.

Aerial vehicles are small, so large frames are cut into overlapping tiles
of the model's input size (sliced inference); tile results are shifted back
into frame pixels, boxes cut by a tile edge are merged with their other
halves, and NMS runs over all tiles.

Model class names come from the model's metadata (``names``, as written by
Ultralytics) or from ``class_names``; a class map turns them into the
dataset's classes (by default the seven-class set person, bicycle,
motorcycle, car, van, truck, bus; VisDrone names such as ``pedestrian`` and
``motor`` are mapped too). Model classes that map to nothing are dropped.

onnxruntime is an optional dependency: ``pip install 'dtdata[onnx]'``.

Example:
    >>> det = OnnxDetector("yolo11s-visdrone.onnx", tile_size=640)  # doctest: +SKIP
    >>> d = det.detect(frame, index=0)  # doctest: +SKIP
    >>> d.labels[:3]  # doctest: +SKIP
    array(['car', 'car', 'bus'], dtype=object)
"""

from __future__ import annotations

import ast
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from dtdata.errors import InputError, MissingDependencyError, RecipeError
from dtdata.types import Detections

__all__ = [
    "DATASET_CLASSES",
    "DEFAULT_CLASS_ALIASES",
    "OnnxDetector",
    "letterbox",
    "decode_yolo",
    "nms",
    "tiles",
]

#: The dataset's classes.
DATASET_CLASSES = ("person", "bicycle", "motorcycle", "car", "van", "truck", "bus")
#: Model class names that the default class map turns into dataset classes.
DEFAULT_CLASS_ALIASES = {
    "pedestrian": "person",
    "people": "person",
    "motor": "motorcycle",
    "motorbike": "motorcycle",
}
_PAD_VALUE = 114


def _ort() -> Any:
    try:
        import onnxruntime
    except ImportError:
        raise MissingDependencyError(
            "the onnx detector needs onnxruntime, which is not installed; "
            "install it with: pip install 'dtdata[onnx]'"
        ) from None
    return onnxruntime


def letterbox(image: np.ndarray, size: tuple[int, int]) -> tuple[np.ndarray, float, tuple[float, float]]:
    """Resize keeping the aspect ratio and pad (grey 114) to ``size = (width, height)``.

    Returns:
        The padded image, the scale ``r`` (input px per image px) and the
        padding ``(left, top)`` in input pixels, so that ``image_px =
        (input_px - pad) / r``.

    Example:
        >>> img, r, pad = letterbox(np.zeros((360, 640, 3), np.uint8), (640, 640))
        >>> img.shape, r, pad
        ((640, 640, 3), 1.0, (0.0, 140.0))
    """
    h, w = image.shape[:2]
    tw, th = size
    r = min(tw / w, th / h)
    nw, nh = int(round(w * r)), int(round(h * r))
    resized = image if (nw, nh) == (w, h) else cv2.resize(image, (nw, nh), interpolation=cv2.INTER_LINEAR)
    left, top = (tw - nw) / 2.0, (th - nh) / 2.0
    pl, pt = int(round(left - 0.1)), int(round(top - 0.1))
    out = cv2.copyMakeBorder(
        resized, pt, th - nh - pt, pl, tw - nw - pl, cv2.BORDER_CONSTANT, value=(_PAD_VALUE,) * 3
    )
    return out, r, (float(pl), float(pt))


def decode_yolo(
    output: np.ndarray, num_classes: int, score_threshold: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Decode a YOLOv8/YOLO11 head ``(1, 4 + nc, N)`` into boxes, scores and class ids.

    Returns:
        ``boxes`` (K, 4) ``x1, y1, x2, y2`` in input pixels, ``scores`` (K,)
        and ``classes`` (K,) for anchors whose best class score reaches
        ``score_threshold``.

    Raises:
        ValueError: The array is not of that shape.
    """
    if output.ndim != 3 or output.shape[0] != 1 or output.shape[1] != 4 + num_classes:
        raise ValueError(f"expected shape (1, {4 + num_classes}, N), got {tuple(output.shape)}")
    p = output[0].T.astype(np.float64)  # (N, 4 + nc)
    cls_scores = p[:, 4:]
    classes = cls_scores.argmax(axis=1)
    scores = cls_scores[np.arange(len(p)), classes]
    keep = scores >= score_threshold
    cx, cy, w, h = p[keep, 0], p[keep, 1], p[keep, 2], p[keep, 3]
    boxes = np.stack([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2], axis=1)
    return boxes, scores[keep], classes[keep]


def nms(boxes: np.ndarray, scores: np.ndarray, classes: np.ndarray, iou_threshold: float) -> np.ndarray:
    """Class-aware greedy non-maximum suppression; indices kept, best score first.

    Example:
        >>> b = np.array([[0, 0, 10, 10], [1, 1, 10, 10], [0, 0, 10, 10.0]])
        >>> nms(b, np.array([0.9, 0.8, 0.7]), np.array([0, 0, 1]), 0.5).tolist()
        [0, 2]
    """
    order = np.argsort(-scores, kind="stable")
    keep: list[int] = []
    area = (boxes[:, 2] - boxes[:, 0]) * (boxes[:, 3] - boxes[:, 1])
    suppressed = np.zeros(len(boxes), bool)
    for i in order:
        if suppressed[i]:
            continue
        keep.append(int(i))
        same = (classes == classes[i]) & ~suppressed
        x1 = np.maximum(boxes[i, 0], boxes[:, 0])
        y1 = np.maximum(boxes[i, 1], boxes[:, 1])
        x2 = np.minimum(boxes[i, 2], boxes[:, 2])
        y2 = np.minimum(boxes[i, 3], boxes[:, 3])
        inter = np.clip(x2 - x1, 0, None) * np.clip(y2 - y1, 0, None)
        iou = inter / np.maximum(area[i] + area - inter, 1e-12)
        suppressed |= same & (iou > iou_threshold)
    return np.array(keep, dtype=int)


def tiles(width: int, height: int, tile: int, overlap: float) -> list[tuple[int, int, int, int]]:
    """Tiles ``(x0, y0, x1, y1)`` of at most ``tile`` px covering the frame, overlapping
    by at least ``overlap`` (a fraction of the tile), spread evenly, the last flush
    with the frame edge.

    Example:
        >>> tiles(1000, 500, 500, 0.2)
        [(0, 0, 500, 500), (250, 0, 750, 500), (500, 0, 1000, 500)]
    """

    def starts(n: int) -> list[int]:
        if n <= tile:
            return [0]
        step = tile * (1.0 - overlap)
        k = int(np.ceil((n - tile) / step)) + 1
        return [int(round(i * (n - tile) / (k - 1))) for i in range(k)]

    return [
        (x, y, min(x + tile, width), min(y + tile, height)) for y in starts(height) for x in starts(width)
    ]


def _model_names(meta: Mapping[str, str]) -> list[str] | None:
    raw = meta.get("names")
    if not raw:
        return None
    try:
        names = ast.literal_eval(raw)
    except (ValueError, SyntaxError):
        return None
    if isinstance(names, dict):
        return [str(names[k]) for k in sorted(names)]
    if isinstance(names, list | tuple):
        return [str(n) for n in names]
    return None


def build_class_map(
    model_names: Sequence[str], class_map: Mapping[str, str | None] | None, where: str = "class_map"
) -> dict[int, str]:
    """Model class index -> dataset class; model classes without one are left out.

    Raises:
        RecipeError: The map names a model class the model does not have, or
            a dataset class outside :data:`DATASET_CLASSES`.
    """
    out: dict[int, str] = {}
    if class_map is None:
        for i, n in enumerate(model_names):
            target = n if n in DATASET_CLASSES else DEFAULT_CLASS_ALIASES.get(n)
            if target is not None:
                out[i] = target
        return out
    index = {n: i for i, n in enumerate(model_names)}
    for src, dst in class_map.items():
        if src not in index:
            raise RecipeError(
                f"{where}.{src}: the model has no class {src!r}; its classes are: {', '.join(model_names)}"
            )
        if dst is None:
            continue
        if dst not in DATASET_CLASSES:
            raise RecipeError(
                f"{where}.{src}: unknown dataset class {dst!r}; expected one of: {', '.join(DATASET_CLASSES)}"
            )
        out[index[src]] = dst
    return out


class OnnxDetector:
    """A YOLOv8/YOLO11 ONNX detection model with letterbox, NMS and tiling.

    Args:
        model: Path of the ``.onnx`` file.
        class_map: Model class name -> dataset class (``None`` drops it);
            default: the model classes that are dataset classes or their
            VisDrone aliases.
        class_names: Model class names when the model carries none.
        score_threshold: Smallest class score kept, 0-1.
        iou_threshold: NMS IoU, 0-1.
        tile_size: Tile side in frame pixels; 0 runs the whole frame at
            once; ``None`` tiles frames larger than twice the model input.
        tile_overlap: Overlap of neighbouring tiles, a fraction of the tile.
        providers: onnxruntime execution providers (default: CPU).

    Raises:
        MissingDependencyError: onnxruntime is not installed.
        InputError: The file is missing, not an ONNX model, or its output
            is not a YOLO detection head.
        RecipeError: The class map names unknown classes.
    """

    def __init__(
        self,
        model: str | Path,
        class_map: Mapping[str, str | None] | None = None,
        class_names: Sequence[str] | None = None,
        score_threshold: float = 0.25,
        iou_threshold: float = 0.45,
        tile_size: int | None = None,
        tile_overlap: float = 0.2,
        providers: Sequence[str] | None = None,
    ) -> None:
        ort = _ort()
        self.path = Path(model)
        if not self.path.is_file():
            raise InputError(f"{self.path}: ONNX model file not found")
        try:
            self.session = ort.InferenceSession(str(self.path), providers=list(providers or ["CPUExecutionProvider"]))
        except Exception as exc:  # onnxruntime raises its own exception types
            msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise InputError(f"{self.path}: not a readable ONNX model ({msg})") from None
        meta = self.session.get_modelmeta().custom_metadata_map or {}
        task = meta.get("task")
        if task is not None and task != "detect":
            raise InputError(
                f"{self.path}: the model's task is {task!r}; expected a detection model (task 'detect')"
            )
        inp = self.session.get_inputs()[0]
        shape = inp.shape
        if len(shape) != 4 or not all(isinstance(s, int) for s in shape[2:]):
            raise InputError(
                f"{self.path}: input {inp.name!r} has shape {shape}; expected (1, 3, height, width) with a fixed size"
            )
        self.input_name = inp.name
        self.input_size = (int(shape[3]), int(shape[2]))  # width, height
        outs = self.session.get_outputs()
        out_shape = outs[0].shape
        names = list(class_names) if class_names else _model_names(meta)
        ch = out_shape[1] if len(out_shape) == 3 else None
        if len(outs) != 1 or len(out_shape) != 3 or not isinstance(ch, int) or ch < 5:
            raise InputError(
                f"{self.path}: output shape {[o.shape for o in outs]} is not a YOLOv8/YOLO11 detection "
                "head; expected one output of shape (1, 4 + classes, anchors)"
            )
        if names is None:
            names = [f"class{i}" for i in range(ch - 4)]
        if ch != 4 + len(names):
            raise InputError(
                f"{self.path}: output has {ch} channels but the model names {len(names)} classes; "
                f"expected (1, 4 + {len(names)}, anchors), a YOLOv8/YOLO11 detection head"
            )
        self.model_names = names
        self.class_of = build_class_map(names, class_map)
        self.score_threshold = float(score_threshold)
        self.iou_threshold = float(iou_threshold)
        self.tile_size = tile_size
        self.tile_overlap = float(tile_overlap)

    def _infer(self, image: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Boxes (image px), scores and model class ids of one image (BGR)."""
        lb, r, (px, py) = letterbox(image, self.input_size)
        blob = cv2.cvtColor(lb, cv2.COLOR_BGR2RGB).transpose(2, 0, 1)[None].astype(np.float32) / 255.0
        out = self.session.run(None, {self.input_name: blob})[0]
        try:
            boxes, scores, classes = decode_yolo(np.asarray(out), len(self.model_names), self.score_threshold)
        except ValueError as exc:
            raise InputError(f"{self.path}: model output is not a YOLO detection head: {exc}") from None
        boxes = (boxes - np.array([px, py, px, py])) / r
        h, w = image.shape[:2]
        boxes[:, [0, 2]] = boxes[:, [0, 2]].clip(0, w)
        boxes[:, [1, 3]] = boxes[:, [1, 3]].clip(0, h)
        return boxes, scores, classes

    def detect(self, frame: np.ndarray, index: int, valid: np.ndarray | None = None, space: str = "reference") -> Detections:
        """Detect vehicles in one frame (BGR uint8).

        Args:
            frame: The image (usually warped into reference pixels).
            index: Its frame index.
            valid: Optional uint8 mask; boxes whose centre falls outside are dropped.
            space: The pixel space of ``frame``, recorded in the result.

        Returns:
            Detections with dataset class labels, scores and boxes in ``frame``'s pixels.
        """
        h, w = frame.shape[:2]
        tile = self.tile_size
        if tile is None:
            tile = max(self.input_size) if max(w, h) > 2 * max(self.input_size) else 0
        parts = [(0, 0, w, h)] if not tile else tiles(w, h, int(tile), self.tile_overlap)
        all_b, all_s, all_c, cut = [], [], [], []
        for x0, y0, x1, y1 in parts:
            b, s, c = self._infer(frame[y0:y1, x0:x1])
            b = b + np.array([x0, y0, x0, y0])
            # Boxes touching an inner tile edge are only part of a vehicle.
            edge = np.zeros(len(b), bool)
            m = 2.0
            if x0 > 0:
                edge |= b[:, 0] <= x0 + m
            if y0 > 0:
                edge |= b[:, 1] <= y0 + m
            if x1 < w:
                edge |= b[:, 2] >= x1 - m
            if y1 < h:
                edge |= b[:, 3] >= y1 - m
            all_b.append(b)
            all_s.append(s)
            all_c.append(c)
            cut.append(edge)
        boxes = np.concatenate(all_b) if all_b else np.zeros((0, 4))
        scores = np.concatenate(all_s) if all_s else np.zeros(0)
        classes = np.concatenate(all_c) if all_c else np.zeros(0, int)
        edge = np.concatenate(cut) if cut else np.zeros(0, bool)
        mapped = np.array([int(c) in self.class_of for c in classes], bool)
        boxes, scores, classes, edge = boxes[mapped], scores[mapped], classes[mapped], edge[mapped]
        if len(parts) > 1:
            boxes, scores, classes = _merge_tiles(boxes, scores, classes, edge, self.iou_threshold)
        keep = nms(boxes, scores, classes, self.iou_threshold)
        boxes, scores, classes = boxes[keep], scores[keep], classes[keep]
        if valid is not None and len(boxes):
            cx = ((boxes[:, 0] + boxes[:, 2]) / 2).astype(int).clip(0, w - 1)
            cy = ((boxes[:, 1] + boxes[:, 3]) / 2).astype(int).clip(0, h - 1)
            ok = valid[cy, cx] > 0
            boxes, scores, classes = boxes[ok], scores[ok], classes[ok]
        labels = np.array([self.class_of[int(c)] for c in classes], dtype=object)
        # YOLO boxes span the picture as [0, width]; dtdata's pixel centres are at integers.
        return Detections(
            frame=index, boxes=boxes.reshape(-1, 4) - 0.5, scores=scores, space=space, labels=labels
        )


def _merge_tiles(
    boxes: np.ndarray, scores: np.ndarray, classes: np.ndarray, edge: np.ndarray, iou_threshold: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Join the pieces of vehicles cut by tile edges.

    A piece (a box touching an inner tile edge) that lies mostly (60 % of
    its area) inside a same-class box is dropped if that box is whole, and
    the two are replaced by their union if both are pieces (the halves
    of one vehicle on either side of a seam).
    """
    boxes = boxes.copy()
    alive = np.ones(len(boxes), bool)
    area = (boxes[:, 2] - boxes[:, 0]) * (boxes[:, 3] - boxes[:, 1])
    order = np.argsort(-scores, kind="stable")
    for i in order:
        if not alive[i] or not edge[i]:
            continue
        for j in order:
            if j == i or not alive[j] or classes[j] != classes[i]:
                continue
            ix = min(boxes[i, 2], boxes[j, 2]) - max(boxes[i, 0], boxes[j, 0])
            iy = min(boxes[i, 3], boxes[j, 3]) - max(boxes[i, 1], boxes[j, 1])
            if ix <= 0 or iy <= 0:
                continue
            ios = ix * iy / max(min(area[i], area[j]), 1e-12)
            if ios < 0.6:
                continue
            if edge[j]:
                boxes[j] = [
                    min(boxes[i, 0], boxes[j, 0]),
                    min(boxes[i, 1], boxes[j, 1]),
                    max(boxes[i, 2], boxes[j, 2]),
                    max(boxes[i, 3], boxes[j, 3]),
                ]
                area[j] = (boxes[j, 2] - boxes[j, 0]) * (boxes[j, 3] - boxes[j, 1])
                scores[j] = max(scores[i], scores[j])
                edge[j] = False
            alive[i] = False
            break
    return boxes[alive], scores[alive], classes[alive]
