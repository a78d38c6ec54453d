"""Run a learned detector (a model in dtdata's own layout) with onnxruntime.

A model in dtdata's layout is an ONNX file written by ``dtdata
train-detector``: its metadata carries ``dtdata_model`` (the layout's
version), the class names, the output stride and the car length in pixels
that it was trained around (``car_px``). Frames are resized so that cars
come out near that length: from the ground sampling distance where it is
known (``gsd``, metres per pixel), or by ``scale``; with neither, frames run
at their own size (the model was trained on cars 12-64 px long). Large
frames run in tiles that overlap; each box belongs to the tile that holds
its centre away from the seams.

Where the installed onnxruntime offers the CUDA execution provider
(``onnxruntime-gpu``), it is used; otherwise the CPU.

Example:
    >>> det = LearnedDetector()  # the shipped default model  # doctest: +SKIP
    >>> d = det.detect(frame, index=0)  # doctest: +SKIP
    >>> d.oriented[:1]  # cx, cy, length, width, angle  # doctest: +SKIP
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from dtdata.boxes import oriented_to_axis
from dtdata.detect.learned.decode import decode_heads, suppress
from dtdata.errors import InputError, MissingDependencyError
from dtdata.types import Detections
from dtdata.vehicles import VEHICLE_DIMS_M

__all__ = ["LearnedDetector", "MODEL_FORMAT", "default_model_path", "providers_available", "read_model_info"]

#: The ``dtdata_model`` metadata value of a model in dtdata's own layout.
MODEL_FORMAT = "centernet-obb/1"
#: The largest side, in model input pixels, run as one piece.
MAX_PIECE = 2048
_PAD = 16
#: The length of a typical car, in metres (the scale reference).
CAR_LENGTH_M = VEHICLE_DIMS_M["car"][0]


def default_model_path() -> Path:
    """The default model shipped inside the package."""
    return Path(__file__).resolve().parents[2] / "models" / "vehicles.onnx"


def _ort() -> Any:
    try:
        import onnxruntime
    except ImportError:
        raise MissingDependencyError(
            "the learned detector needs onnxruntime, which is not installed; install it with: pip install onnxruntime"
        ) from None
    return onnxruntime


def providers_available() -> list[str]:
    """onnxruntime execution providers to use: CUDA first where the build offers it, then the CPU."""
    avail = _ort().get_available_providers()
    return [p for p in ("CUDAExecutionProvider", "CPUExecutionProvider") if p in avail] or ["CPUExecutionProvider"]


def read_model_info(session: Any, path: Path) -> dict[str, Any]:
    """The metadata of a model in dtdata's layout, checked against its output.

    Raises:
        InputError: Not dtdata's layout, or an output that does not match it.
    """
    meta = session.get_modelmeta().custom_metadata_map or {}
    if meta.get("dtdata_model") != MODEL_FORMAT:
        found = meta.get("dtdata_model")
        what = f"its layout is {found!r}" if found else "it has no dtdata_model metadata"
        raise InputError(
            f"{path}: not a model in dtdata's own layout ({what}; expected {MODEL_FORMAT!r}); "
            "YOLO exports run with detector: {name: onnx}"
        )
    try:
        classes = [str(c) for c in json.loads(meta["classes"])]
        stride = int(meta["stride"])
        car_px = float(meta["car_px"])
    except (KeyError, ValueError, TypeError) as exc:
        raise InputError(f"{path}: metadata of dtdata's layout is incomplete or malformed ({exc})") from None
    outs = session.get_outputs()
    shape = outs[0].shape if outs else None
    want = 7 + len(classes)
    if len(outs) != 1 or len(shape) != 4 or shape[1] != want:
        got = [o.shape for o in outs]
        raise InputError(
            f"{path}: output {got} does not match dtdata's layout; expected one output (N, {want}, H/{stride}, W/{stride}) "
            f"for {len(classes)} classes"
        )
    inp = session.get_inputs()
    if len(inp) != 1 or len(inp[0].shape) != 4:
        raise InputError(f"{path}: expected one input (N, 3, H, W), got {[i.shape for i in inp]}")
    return {
        "classes": classes,
        "stride": stride,
        "car_px": car_px,
        "score_threshold": float(meta.get("score_threshold", 0.3)),
        "input": inp[0].name,
        "metadata": dict(meta),
    }


class LearnedDetector:
    """Oriented vehicle boxes from a model in dtdata's layout.

    Args:
        model: The ``.onnx`` file; default: the shipped model.
        score_threshold: Smallest centre likelihood kept (default: the model's).
        gsd: Ground sampling distance in metres per pixel of the frames
            given to :meth:`detect`; sets the scale.
        scale: Resize factor of the frames (overrides ``gsd``).
        tile_overlap: Overlap of tiles in model pixels.
        providers: onnxruntime execution providers (default: CUDA where
            available, else CPU).
        threads: CPU threads of onnxruntime (default: its own choice).

    Raises:
        MissingDependencyError: onnxruntime is not installed.
        InputError: The file is missing, not ONNX, or not a model in dtdata's layout.
    """

    def __init__(
        self,
        model: str | Path | None = None,
        score_threshold: float | None = None,
        gsd: float | None = None,
        scale: float | None = None,
        tile_overlap: int = 96,
        providers: Sequence[str] | None = None,
        threads: int | None = None,
    ) -> None:
        ort = _ort()
        self.path = Path(model) if model is not None else default_model_path()
        if not self.path.is_file():
            raise InputError(f"{self.path}: model file not found")
        opts = ort.SessionOptions()
        if threads:
            opts.intra_op_num_threads = int(threads)
        opts.log_severity_level = 3
        try:
            self.session = ort.InferenceSession(str(self.path), opts, providers=list(providers or providers_available()))
        except Exception as exc:  # onnxruntime raises its own exception types
            msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise InputError(f"{self.path}: not a readable ONNX model ({msg[:200]})") from None
        info = read_model_info(self.session, self.path)
        self.classes: list[str] = info["classes"]
        self.stride: int = info["stride"]
        self.car_px: float = info["car_px"]
        self.input_name: str = info["input"]
        self.metadata: dict[str, str] = info["metadata"]
        self.score_threshold = float(info["score_threshold"] if score_threshold is None else score_threshold)
        if scale is not None:
            self.scale = float(scale)
        elif gsd is not None:
            self.scale = self.scale_for_gsd(float(gsd))
        else:
            self.scale = 1.0
        if not 0.05 <= self.scale <= 8.0:
            raise InputError(f"{self.path}: scale {self.scale:.3g} is out of range; expected 0.05 to 8 (check gsd or scale)")
        self.tile_overlap = int(tile_overlap)

    def scale_for_gsd(self, gsd: float) -> float:
        """The resize factor that makes a 4.5 m car ``car_px`` long at ``gsd`` metres per pixel."""
        return self.car_px * gsd / CAR_LENGTH_M

    def estimate_scale(
        self, frame: np.ndarray, trials: Sequence[float] = (1.0, 0.5, 0.25, 2.0), min_cars: int = 5, score: float = 0.5
    ) -> tuple[float, float, int]:
        """The scale that brings this frame's cars to ``car_px``, for frames of unknown ground size.

        The frame runs at each trial scale in turn until one finds at least
        ``min_cars`` cars at ``score`` or above; the scale is ``car_px``
        over their median length in frame pixels. Where no trial finds
        enough, the scale stays as it is.

        Returns:
            The scale, the median car length in frame pixels (NaN where
            none) and the number of cars it rests on.
        """
        keep = self.scale
        car = self.classes.index("car") if "car" in self.classes else -1
        try:
            for trial in trials:
                self.scale = float(trial)
                boxes, scores, classes = self.detect_oriented(frame)
                ok = (scores >= score) & ((classes == car) if car >= 0 else True)
                if int(ok.sum()) >= min_cars:
                    length = float(np.median(boxes[ok, 2]))
                    return float(np.clip(self.car_px / length, 0.05, 8.0)), length, int(ok.sum())
        finally:
            self.scale = keep
        return keep, float("nan"), 0

    def _run(self, image: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        h, w = image.shape[:2]
        ph, pw = -h % _PAD, -w % _PAD
        if ph or pw:
            image = cv2.copyMakeBorder(image, 0, ph, 0, pw, cv2.BORDER_CONSTANT, value=(114, 114, 114))
        blob = np.ascontiguousarray(image[..., ::-1].transpose(2, 0, 1)[None], np.float32) / 255.0
        heads = self.session.run(None, {self.input_name: blob})[0][0]
        return decode_heads(heads, len(self.classes), self.stride, self.score_threshold)

    def detect_oriented(self, frame: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Oriented boxes (frame pixels), scores and class indices of one BGR frame."""
        h, w = frame.shape[:2]
        s = self.scale
        img = frame if s == 1.0 else cv2.resize(
            frame, (max(1, round(w * s)), max(1, round(h * s))),
            interpolation=cv2.INTER_AREA if s < 1 else cv2.INTER_LINEAR,
        )  # fmt: skip
        sy, sx = img.shape[0] / h, img.shape[1] / w
        ih, iw = img.shape[:2]
        parts = _pieces(iw, ih, MAX_PIECE, self.tile_overlap)
        all_b, all_s, all_c = [], [], []
        for x0, y0, x1, y1, core in parts:
            b, sc, c = self._run(img[y0:y1, x0:x1])
            b[:, 0] += x0
            b[:, 1] += y0
            cx0, cy0, cx1, cy1 = core
            own = (b[:, 0] >= cx0) & (b[:, 0] < cx1) & (b[:, 1] >= cy0) & (b[:, 1] < cy1)
            all_b.append(b[own])
            all_s.append(sc[own])
            all_c.append(c[own])
        boxes = np.concatenate(all_b) if all_b else np.zeros((0, 5))
        scores = np.concatenate(all_s) if all_s else np.zeros(0)
        classes = np.concatenate(all_c) if all_c else np.zeros(0, np.int64)
        keep = suppress(boxes, scores)
        boxes, scores, classes = boxes[keep], scores[keep], classes[keep]
        if len(boxes):
            # Model pixels back to frame pixels (centres at integers in both).
            boxes = boxes.copy()
            boxes[:, 0] = (boxes[:, 0] + 0.5) / sx - 0.5
            boxes[:, 1] = (boxes[:, 1] + 0.5) / sy - 0.5
            boxes[:, 2:4] /= (sx + sy) / 2
        return boxes, scores, classes

    def detect(self, frame: np.ndarray, index: int, valid: np.ndarray | None = None, space: str = "reference") -> Detections:
        """Detect vehicles in one frame (BGR uint8).

        Args:
            frame: The image (usually warped into reference pixels).
            index: Its frame index.
            valid: Optional uint8 mask; boxes whose centre falls outside are dropped.
            space: The pixel space of ``frame``, recorded in the result.
        """
        boxes, scores, classes = self.detect_oriented(frame)
        if valid is not None and len(boxes):
            h, w = frame.shape[:2]
            cx = np.round(boxes[:, 0]).astype(int).clip(0, w - 1)
            cy = np.round(boxes[:, 1]).astype(int).clip(0, h - 1)
            ok = valid[cy, cx] > 0
            boxes, scores, classes = boxes[ok], scores[ok], classes[ok]
        labels = np.array([self.classes[int(c)] for c in classes], dtype=object)
        return Detections(
            frame=index, boxes=oriented_to_axis(boxes).reshape(-1, 4), scores=scores, space=space,
            oriented=boxes.reshape(-1, 5), labels=labels,
        )  # fmt: skip


def _pieces(w: int, h: int, size: int, overlap: int) -> list[tuple[int, int, int, int, tuple[float, float, float, float]]]:
    """Pieces ``(x0, y0, x1, y1, core)`` of at most ``size`` px; each centre belongs to one core."""

    def spans(n: int) -> list[tuple[int, int, float, float]]:
        if n <= size:
            return [(0, n, 0.0, float(n))]
        k = int(np.ceil((n - overlap) / (size - overlap)))
        starts = [round(i * (n - size) / (k - 1)) for i in range(k)]
        out = []
        for i, s0 in enumerate(starts):
            lo = 0.0 if i == 0 else (s0 + starts[i - 1] + size) / 2.0
            hi = float(n) if i == k - 1 else (starts[i + 1] + s0 + size) / 2.0
            out.append((s0, s0 + size, lo, hi))
        return out

    return [
        (x0, y0, x1, y1, (cx0, cy0, cx1, cy1))
        for y0, y1, cy0, cy1 in spans(h)
        for x0, x1, cx0, cx1 in spans(w)
    ]
