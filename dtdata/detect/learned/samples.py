"""Training samples for the learned detector: crops, augmentation and targets (numpy, OpenCV).

A sample is a square crop with the oriented boxes it holds. Crops come from
labelled images (:class:`LabelledImage`: real frames with their labels) or
from :func:`dtdata.detect.learned.scenes.render_scene`. Each is augmented
for what changes between sites: the ground sampling distance (cars 12-64 px
long), rotation and mirroring, colour and white balance, haze, blur,
noise and compression. :func:`encode_targets` turns the boxes into the
model's training targets.

Every sample is drawn from its own generator, seeded by ``(seed, epoch,
index)``, so a run is the same however it is split into sittings.

Example:
    >>> import numpy as np
    >>> img, boxes, classes = synthetic_sample(np.random.default_rng(1), 128, (12.0, 64.0))
    >>> t = encode_targets(boxes, classes, 128, stride=4)
    >>> t["heat"].shape, t["heat"].max() <= 1.0
    ((32, 32), True)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from dtdata.detect.learned.scenes import render_scene

__all__ = ["LabelledImage", "crop_sample", "synthetic_sample", "augment", "encode_targets"]


@dataclass
class LabelledImage:
    """A labelled picture: oriented boxes ``cx, cy, length, width, angle`` (pixels) and class indices."""

    image: np.ndarray
    boxes: np.ndarray
    classes: np.ndarray
    name: str = ""
    ignore: np.ndarray | None = None
    _pyramid: list[np.ndarray] = field(default_factory=list, repr=False)

    @property
    def car_px(self) -> float:
        """Median length of its boxes in pixels (the scale of its vehicles)."""
        small = self.boxes[self.boxes[:, 2] < np.percentile(self.boxes[:, 2], 80) + 1e-9, 2]
        return float(np.median(small if len(small) else self.boxes[:, 2]))

    def level(self, scale: float) -> tuple[np.ndarray, float]:
        """The pyramid level to warp from for ``scale`` (< 1 shrinks), and that level's factor."""
        if not self._pyramid:
            self._pyramid.append(self.image)
            while min(self._pyramid[-1].shape[:2]) > 256:
                self._pyramid.append(cv2.pyrDown(self._pyramid[-1]))
        k = 0
        while k + 1 < len(self._pyramid) and scale * (2 ** (k + 1)) <= 1.0:
            k += 1
        return self._pyramid[k], 0.5**k


def _log_uniform(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))


def crop_sample(
    rng: np.random.Generator, item: LabelledImage, size: int, car_px_range: tuple[float, float]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A rotated, scaled crop of a labelled image, mostly around its vehicles."""
    target = _log_uniform(rng, *car_px_range)
    scale = target / item.car_px
    src, f = item.level(scale)
    h, w = item.image.shape[:2]
    if len(item.boxes) and rng.random() < 0.75:
        c = item.boxes[rng.integers(len(item.boxes)), :2] + rng.normal(0, size / scale / 4, 2)
    else:
        c = rng.uniform([0, 0], [w, h])
    theta = rng.uniform(0, 360)
    flip = rng.random() < 0.5
    rot = cv2.getRotationMatrix2D((0.0, 0.0), theta, scale)[:, :2]
    if flip:
        rot = rot @ np.diag([-1.0, 1.0])
    # Full-resolution pixel p -> crop pixel: rot @ (p - c) + size/2 (pixel centres at integers).
    t = np.array([(size - 1) / 2, (size - 1) / 2]) - rot @ c
    # Pixel of the pyramid level q relates to full-resolution p by p = (q + 0.5) / f - 0.5.
    a_lvl = rot / f
    t_lvl = t + rot @ np.array([0.5 / f - 0.5, 0.5 / f - 0.5])
    m = np.hstack([a_lvl, t_lvl[:, None]])
    fill = tuple(float(x) for x in rng.uniform(0, 255, 3))
    img = cv2.warpAffine(src, m, (size, size), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=fill)
    boxes = _transform(item.boxes, rot, t)
    inside = (boxes[:, 0] >= 0) & (boxes[:, 0] < size) & (boxes[:, 1] >= 0) & (boxes[:, 1] < size)
    classes = item.classes
    if item.ignore is not None:  # an ignored box is painted over rather than learned either way
        for b in boxes[inside & item.ignore]:
            pts = cv2.boxPoints(((b[0], b[1]), (b[2] * 1.1, b[3] * 1.1), b[4]))
            cv2.fillPoly(img, [np.round(pts).astype(np.int32)], fill)
        inside &= ~item.ignore
    return img, boxes[inside], classes[inside]


def _transform(boxes: np.ndarray, rot: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Oriented boxes through ``p -> rot @ p + t`` (rot a similarity, possibly mirrored)."""
    if not len(boxes):
        return boxes.reshape(0, 5).copy()
    s = math.sqrt(abs(np.linalg.det(rot)))
    c = boxes[:, :2] @ rot.T + t
    rad = np.radians(boxes[:, 4])
    d = np.stack([np.cos(rad), np.sin(rad)], axis=1) @ rot.T
    ang = np.degrees(np.arctan2(d[:, 1], d[:, 0]))
    ang = (ang + 90.0) % 180.0 - 90.0
    ang = np.where(ang <= -90.0, ang + 180.0, ang)
    return np.column_stack([c, boxes[:, 2] * s, boxes[:, 3] * s, ang])


def synthetic_sample(
    rng: np.random.Generator, size: int, car_px_range: tuple[float, float], style: str | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A synthetic scene at a random ground sampling distance."""
    return render_scene(rng, size, _log_uniform(rng, *car_px_range), style)


def augment(rng: np.random.Generator, img: np.ndarray) -> np.ndarray:
    """Colour, white balance, haze, blur, noise and JPEG compression (BGR uint8 in and out)."""
    x = img.astype(np.float32)
    x *= rng.uniform(0.8, 1.2, 3).astype(np.float32)  # white balance
    x = (x - 128.0) * rng.uniform(0.7, 1.3) + 128.0 + rng.uniform(-30, 30)  # contrast, brightness
    if rng.random() < 0.3:  # saturation
        grey = x.mean(axis=2, keepdims=True)
        x = grey + (x - grey) * rng.uniform(0.3, 1.4)
    if rng.random() < 0.3:  # haze
        a = rng.uniform(0.05, 0.35)
        x = x * (1 - a) + a * rng.uniform(170, 240)
    x = np.clip(x, 0, 255)
    if rng.random() < 0.25:
        x = 255.0 * (x / 255.0) ** rng.uniform(0.7, 1.4)
    if rng.random() < 0.35:
        x = cv2.GaussianBlur(x, (0, 0), rng.uniform(0.3, 1.3))
    if rng.random() < 0.1:  # motion blur of a moving drone
        k = int(rng.integers(3, 6))
        kern = np.zeros((k, k), np.float32)
        kern[k // 2] = 1.0 / k
        kern = cv2.warpAffine(kern, cv2.getRotationMatrix2D(((k - 1) / 2, (k - 1) / 2), rng.uniform(0, 180), 1.0), (k, k))
        x = cv2.filter2D(x, -1, kern / max(kern.sum(), 1e-6))
    if rng.random() < 0.5:
        x = x + rng.normal(0, rng.uniform(1, 8), x.shape).astype(np.float32)
    out = np.clip(x, 0, 255).astype(np.uint8)
    if rng.random() < 0.5:
        q = int(rng.integers(30, 95))
        ok, buf = cv2.imencode(".jpg", out, [cv2.IMWRITE_JPEG_QUALITY, q])
        if ok:
            out = cv2.imdecode(buf, cv2.IMREAD_COLOR)
    return out


def encode_targets(boxes: np.ndarray, classes: np.ndarray, size: int, stride: int) -> dict[str, np.ndarray]:
    """CenterNet targets of one crop.

    Returns:
        ``heat`` (H, W): an oriented Gaussian per vehicle (sigma a sixth of
        its length and width, at least 0.6 cells), 1 at its centre cell;
        ``index`` (M,): flat index of each vehicle's centre cell; ``cls``
        (M,), ``size`` (M, 2) log length and width in cells, ``angle`` (M, 2)
        cos and sin of twice the angle, ``offset`` (M, 2) in cells.
    """
    hh = ww = size // stride
    heat = np.zeros((hh, ww), np.float32)
    gy, gx = np.mgrid[0:hh, 0:ww].astype(np.float32)
    idx, cls, sz, ang, off = [], [], [], [], []
    for b, c in zip(boxes, classes, strict=True):
        cx, cy = (b[0] + 0.5) / stride, (b[1] + 0.5) / stride
        ix, iy = int(math.floor(cx)), int(math.floor(cy))
        if not (0 <= ix < ww and 0 <= iy < hh):
            continue
        rad = math.radians(b[4])
        u = (math.cos(rad), math.sin(rad))
        sl = max(0.6, b[2] / stride / 6.0)
        sw = max(0.6, b[3] / stride / 6.0)
        r = int(math.ceil(3 * max(sl, sw)))
        y0, y1, x0, x1 = max(0, iy - r), min(hh, iy + r + 1), max(0, ix - r), min(ww, ix + r + 1)
        dx, dy = gx[y0:y1, x0:x1] - (ix), gy[y0:y1, x0:x1] - (iy)
        along = dx * u[0] + dy * u[1]
        across = -dx * u[1] + dy * u[0]
        g = np.exp(-0.5 * ((along / sl) ** 2 + (across / sw) ** 2))
        heat[y0:y1, x0:x1] = np.maximum(heat[y0:y1, x0:x1], g)
        idx.append(iy * ww + ix)
        cls.append(int(c))
        sz.append([math.log(max(b[2], 1.0) / stride), math.log(max(b[3], 1.0) / stride)])
        ang.append([math.cos(2 * rad), math.sin(2 * rad)])
        off.append([cx - ix, cy - iy])
    return {
        "heat": heat,
        "index": np.asarray(idx, np.int64),
        "cls": np.asarray(cls, np.int64),
        "size": np.asarray(sz, np.float32).reshape(-1, 2),
        "angle": np.asarray(ang, np.float32).reshape(-1, 2),
        "offset": np.asarray(off, np.float32).reshape(-1, 2),
    }
