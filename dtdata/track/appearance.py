"""Appearance descriptors of detected vehicles, for appearance-aware tracking.

:class:`ColorTexture` (the default, OpenCV only, no model) describes a box
by a hue-saturation histogram (colour) and a histogram of oriented
gradients on the grey image (texture: windscreen, roof edges, markings),
each L2-normalised and weighted equally. It needs no weights and tells
apart vehicles of different colour or shape; it cannot tell apart two
identical white cars.

:class:`OnnxReid` runs a re-identification network exported to ONNX (input
``N x 3 x H x W``, RGB; output ``N x D``) with onnxruntime, installed with
``pip install "dtdata[onnx]"``. The crop is resized to the model's ``H x W``
and normalised with the ImageNet mean and standard deviation, the usual
convention of re-id models.

Both return one unit-length row per box, so ``1 - a @ b`` is the cosine
distance.

Example:
    >>> import numpy as np
    >>> img = np.zeros((100, 100, 3), np.uint8)
    >>> ColorTexture()(img, np.array([[10, 10, 40, 30.0]])).shape
    (1, 160)
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from dtdata.errors import InputError, RecipeError

__all__ = ["ColorTexture", "OnnxReid", "crops"]

_MEAN = np.array([0.485, 0.456, 0.406], np.float32)
_STD = np.array([0.229, 0.224, 0.225], np.float32)


def crops(image: np.ndarray, boxes: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """Boxes cut from ``image`` (clipped to it) and resized to ``size`` (w, h): (N, h, w, 3)."""
    h, w = image.shape[:2]
    out = np.zeros((len(boxes), size[1], size[0], 3), np.uint8)
    for k, b in enumerate(np.asarray(boxes)):
        x1, y1 = int(max(0, np.floor(b[0]))), int(max(0, np.floor(b[1])))
        x2, y2 = int(min(w, np.ceil(b[2]))), int(min(h, np.ceil(b[3])))
        if x2 - x1 >= 2 and y2 - y1 >= 2:
            out[k] = cv2.resize(image[y1:y2, x1:x2], size, interpolation=cv2.INTER_AREA)
    return out


def _unit(a: np.ndarray) -> np.ndarray:
    return a / np.maximum(np.linalg.norm(a, axis=1, keepdims=True), 1e-12)


class ColorTexture:
    """Hue-saturation histogram plus oriented-gradient histograms of a box (OpenCV), 32 + 128 values.

    The box is resized to 32 x 32 pixels; colour is an 8 x 4 hue-saturation
    histogram, texture a histogram of 8 gradient orientations (weighted by
    gradient magnitude, Sobel) in each of 4 x 4 cells.
    """

    dim = 160

    def __call__(self, image: np.ndarray, boxes: np.ndarray) -> np.ndarray:
        """Descriptors (N, 160) of ``boxes`` (x1, y1, x2, y2, pixels of ``image``)."""
        if not len(boxes):
            return np.zeros((0, self.dim))
        patches = crops(image, boxes, (32, 32))
        n = len(boxes)
        colour = np.empty((n, 32))
        for k, p in enumerate(patches):
            hsv = cv2.cvtColor(p, cv2.COLOR_BGR2HSV)
            colour[k] = cv2.calcHist([hsv], [0, 1], None, [8, 4], [0, 180, 0, 256]).ravel()
        grey = patches.astype(np.float32).mean(axis=3)
        gx = np.stack([cv2.Sobel(g, cv2.CV_32F, 1, 0, ksize=3) for g in grey])
        gy = np.stack([cv2.Sobel(g, cv2.CV_32F, 0, 1, ksize=3) for g in grey])
        mag = np.hypot(gx, gy)
        ang = (np.arctan2(gy, gx) % np.pi) / np.pi * 8  # unsigned orientation, 8 bins
        bins = np.minimum(ang.astype(np.int64), 7)
        cell = (np.arange(32) // 8)[:, None] * 4 + (np.arange(32) // 8)[None, :]  # 4 x 4 cells
        idx = (cell[None] * 8 + bins).reshape(n, -1)
        texture = np.zeros((n, 128))
        np.add.at(texture, (np.repeat(np.arange(n), 32 * 32), idx.ravel()), mag.reshape(n, -1).ravel())
        return _unit(np.concatenate([_unit(colour), _unit(texture)], axis=1))


class OnnxReid:
    """A re-identification model in ONNX format.

    Args:
        path: The ``.onnx`` file.

    Raises:
        RecipeError: onnxruntime is not installed.
        InputError: The file cannot be loaded, or its input is not
            ``N x 3 x H x W`` with fixed ``H`` and ``W``, or its output is not
            ``N x D``.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        try:
            import onnxruntime as ort
        except ImportError:
            raise RecipeError(
                f"{self.path}: an ONNX re-id model needs onnxruntime; install it with pip install \"dtdata[onnx]\""
            ) from None
        if not self.path.is_file():
            raise InputError(f"{self.path}: re-id model file not found")
        try:
            self.session = ort.InferenceSession(str(self.path), providers=["CPUExecutionProvider"])
        except Exception as exc:  # onnxruntime raises its own exception types
            raise InputError(f"{self.path}: cannot load ONNX model: {exc}") from None
        inp = self.session.get_inputs()[0]
        shape = list(inp.shape)
        ok = len(shape) == 4 and shape[1] == 3 and all(isinstance(s, int) and s > 0 for s in shape[2:])
        if not ok:
            raise InputError(
                f"{self.path}: re-id model input {inp.name!r} has shape {shape}; expected "
                "[N, 3, H, W] (RGB crops, fixed height and width)"
            )
        out = self.session.get_outputs()[0]
        if len(out.shape) != 2:
            raise InputError(
                f"{self.path}: re-id model output {out.name!r} has shape {list(out.shape)}; expected [N, D]"
            )
        self._input = inp.name
        self._size = (int(shape[3]), int(shape[2]))
        self._batch = shape[0] if isinstance(shape[0], int) else None

    def __call__(self, image: np.ndarray, boxes: np.ndarray) -> np.ndarray:
        """Unit-length embeddings (N, D) of ``boxes`` in ``image`` (BGR)."""
        if not len(boxes):
            d = self.session.get_outputs()[0].shape[1]
            return np.zeros((0, d if isinstance(d, int) else 0))
        p = crops(image, boxes, self._size)[..., ::-1].astype(np.float32) / 255.0
        x = ((p - _MEAN) / _STD).transpose(0, 3, 1, 2).copy()
        step = self._batch or len(x)
        parts = [self.session.run(None, {self._input: x[i : i + step]})[0] for i in range(0, len(x), step)]
        return _unit(np.concatenate(parts).astype(np.float64))
