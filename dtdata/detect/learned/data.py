"""Labelled images for training: read a user's labels into :class:`LabelledImage` items.

A :class:`~dtdata.detect.learned.config.LabelSource` names one image and its
label file, or a folder of images with same-named label files (or the
Ultralytics ``images/`` + ``labels/`` layout). Label formats are those of
:func:`dtdata.formats.labels.read_labels` for single pictures: ``yolo``
(axis-aligned), ``yolo-obb``, ``dota`` and ``cvat-images`` (one XML file
for the folder). A video comes with one label file for all its frames,
MOTChallenge (``mot``) or CVAT for video 1.1 (``cvat-video``); of its
labelled frames, ``frames`` spread evenly over the clip are decoded and
kept (the rest of the video is streamed past). Class names must be classes the model knows
(:data:`~dtdata.detect.learned.scenes.CLASSES`, with a few common aliases).

Example:
    >>> from dtdata.detect.learned.config import LabelSource
    >>> items = load_sources([LabelSource("A_frame_0000.jpg", format="yolo-obb", names=("bus", "car", "truck"))])  # doctest: +SKIP
    >>> len(items[0].boxes)  # doctest: +SKIP
    102
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator, Sequence
from pathlib import Path
from types import SimpleNamespace
from typing import Any, Protocol

import cv2
import numpy as np

from dtdata.boxes import oriented_to_axis
from dtdata.detect.learned.config import LabelSource
from dtdata.detect.learned.samples import LabelledImage
from dtdata.detect.learned.scenes import CLASSES
from dtdata.errors import InputError

__all__ = ["load_sources", "class_index", "CLASS_ALIASES"]

#: Label names taken as one of the model's classes.
CLASS_ALIASES = {
    "motor": "motorcycle",
    "motorbike": "motorcycle",
    "minivan": "van",
    "lorry": "truck",
    "coach": "bus",
    "vehicle": "car",
}
_IMAGES = (".jpg", ".jpeg", ".png", ".bmp", ".tif", ".tiff")
_VIDEOS = (".mp4", ".mov", ".avi", ".mkv", ".m4v", ".ts", ".mts")
#: Label formats of a video source.
VIDEO_FORMATS = ("mot", "cvat-video")


def class_index(name: str, where: str) -> int:
    """The model's class index of a label name.

    Raises:
        InputError: A class the model does not know.
    """
    n = str(name).strip().lower()
    n = CLASS_ALIASES.get(n, n)
    if n not in CLASSES:
        raise InputError(
            f"{where}: class {name!r} is not one the model knows; expected one of: {', '.join(CLASSES)} "
            "(name the file's classes with names:)"
        )
    return CLASSES.index(n)


def _read_image(path: Path) -> np.ndarray:
    if not path.is_file():
        raise InputError(f"{path}: image not found")
    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if img is None:
        raise InputError(f"{path}: cannot read the image; expected a JPEG, PNG, BMP or TIFF picture")
    return img


def _item(image: Path, labels: Path, src: LabelSource) -> LabelledImage:
    from dtdata.formats.labels import read_labels

    img = _read_image(image)
    h, w = img.shape[:2]
    rows = read_labels(labels, src.format, (w, h), list(src.names) or None)
    return _labelled(img, image.name, labels, rows)


def _labelled(img: np.ndarray, name: str, labels: Path, rows) -> LabelledImage:  # noqa: ANN001
    """One picture and its rows (:class:`~dtdata.formats.detections.BoxRows` of that picture)."""
    h, w = img.shape[:2]
    if rows.oriented is not None:
        boxes = np.asarray(rows.oriented, np.float64).reshape(-1, 5)
    else:  # axis-aligned labels: the long side along the box's longer axis
        b = np.asarray(rows.boxes, np.float64).reshape(-1, 4)
        bw, bh = b[:, 2] - b[:, 0], b[:, 3] - b[:, 1]
        boxes = np.column_stack(
            [(b[:, 0] + b[:, 2]) / 2, (b[:, 1] + b[:, 3]) / 2, np.maximum(bw, bh), np.minimum(bw, bh), np.where(bw >= bh, 0.0, 90.0)]
        )
    classes = np.array([class_index(str(n), str(labels)) for n in rows.labels], np.int64)
    ignore = None if rows.ignore is None else np.asarray(rows.ignore, bool)
    if not len(boxes):
        raise InputError(f"{labels}: no labelled vehicles; expected at least one box")
    hull = oriented_to_axis(boxes)
    if (hull[:, 2] < -0.5).any() or (hull[:, 3] < -0.5).any() or (hull[:, 0] > w).any() or (hull[:, 1] > h).any():
        raise InputError(f"{labels}: a box lies outside the {w}x{h} image {name}; expected labels of that image")
    return LabelledImage(image=img, boxes=boxes, classes=classes, name=name, ignore=ignore)


class VideoReader(Protocol):
    """What reads a labelled video (:mod:`dtdata.video.decode` is one): its size and frame count, and
    its frames ``first`` to ``stop - 1`` as ``(index, BGR image)``."""

    def probe(self, path: Path) -> Any: ...  # with width, height and num_frames

    def iter_frames(self, path: Path, first: int, stop: int) -> Iterator[tuple[int, np.ndarray]]: ...


def _video_items(video: Path, src: LabelSource, reader: VideoReader | None) -> list[LabelledImage]:
    """``src.frames`` labelled frames of a video, spread evenly over its labelled frames."""
    from dtdata.formats.detections import read_boxes

    if reader is None:
        raise InputError(f"{video}: a video source needs a video reader (load_sources(..., video=dtdata.video.decode))")
    if src.format not in VIDEO_FORMATS:
        raise InputError(f"{video}: labels of a video are {' or '.join(VIDEO_FORMATS)}; got format {src.format!r}")
    if not src.labels:
        raise InputError(f"{video}: a video needs its label file (labels: a MOTChallenge txt or CVAT for video 1.1 XML)")
    labels = Path(src.labels)
    info = reader.probe(video)
    names = {k + 1: n for k, n in enumerate(src.names)} if src.format == "mot" and src.names else None
    rows = read_boxes(labels, src.format, (info.width, info.height), names)
    if len(rows.frame) and (rows.labels == "unknown").all() and len(src.names) == 1:
        # A MOT file without a class column: names: [car] says what every box is.
        rows = dataclasses.replace(rows, labels=np.full(len(rows.frame), src.names[0], dtype=object))
    frames = np.unique(rows.frame)
    if not len(frames):
        raise InputError(f"{labels}: no labelled vehicles; expected at least one box")
    if frames[-1] >= info.num_frames:
        raise InputError(
            f"{labels}: labels frame {frames[-1] + 1} (1-based), but {video.name} has {info.num_frames} frames; "
            "expected the labels of that video"
        )
    pick = np.unique(frames[np.linspace(0, len(frames) - 1, min(src.frames, len(frames))).round().astype(int)])
    wanted = set(pick.tolist())
    items = []
    for i, img in reader.iter_frames(video, int(pick[0]), int(pick[-1]) + 1):
        if i in wanted:
            sel = np.flatnonzero(rows.frame == i)
            picture = SimpleNamespace(
                boxes=rows.boxes[sel], labels=rows.labels[sel],
                oriented=None if rows.oriented is None else rows.oriented[sel],
                ignore=None if rows.ignore is None else rows.ignore[sel],
            )  # fmt: skip
            items.append(_labelled(img, f"{video.name}#{i + 1}", labels, picture))
    return items


def load_sources(sources: Sequence[LabelSource], video: VideoReader | None = None) -> list[LabelledImage]:
    """Read every source's images and labels; ``video`` reads the sources that are videos.

    Raises:
        InputError: A missing or unreadable image, a folder with no labelled
            images, malformed labels, or classes the model does not know.
    """
    from dtdata.formats.labels import image_label_pairs

    items: list[LabelledImage] = []
    for src in sources:
        p = Path(src.path)
        if p.is_dir():
            if src.format == "cvat-images":
                raise InputError(f"{p}: for cvat-images name the image folder as path and the XML file as labels")
            for image, labels in image_label_pairs(p):
                items.append(_item(image, labels, src))
            continue
        if not p.exists():
            raise InputError(f"{p}: not found; expected an image or a folder of labelled images")
        if p.suffix.lower() in _VIDEOS or src.format in VIDEO_FORMATS:
            items.extend(_video_items(p, src, video))
            continue
        if p.suffix.lower() not in _IMAGES:
            raise InputError(f"{p}: not an image; expected one of {', '.join(_IMAGES)}, a video or a folder")
        labels = Path(src.labels) if src.labels else p.with_suffix(".txt")
        items.append(_item(p, labels, src))
    return items
