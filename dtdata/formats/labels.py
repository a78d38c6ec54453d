"""Training labels: YOLO (axis-aligned and OBB), DOTA, CVAT and MOT, images paired with labels, YOLO OBB out.

:func:`read_labels` reads the label files a detector is trained and scored
on, as :class:`~dtdata.formats.detections.BoxRows`; oriented formats fill
``BoxRows.oriented`` (``cx, cy, length, width, angle``, the convention of
:attr:`dtdata.types.Detections.oriented`) and give, as ``boxes``, the
axis-aligned hull of each box's corners.

- ``yolo-obb`` (Ultralytics OBB): ``class x1 y1 x2 y2 x3 y3 x4 y4 [conf]``,
  the four corners normalised to [0, 1] by the frame size.
- ``dota``: ``x1 y1 x2 y2 x3 y3 x4 y4 classname [difficult]`` in pixels,
  after optional ``imagesource:`` and ``gsd:`` header lines; difficult
  boxes are kept, marked in ``BoxRows.ignore``.

A single file is frame 0; a folder holds one file per image, its frame the
trailing number of the file name as written (``A_frame_0027.txt`` is frame
27), so a folder of predictions pairs with a folder of labels by name.
:func:`read_labels` numbers axis-aligned ``yolo`` files so too (where
:func:`~dtdata.formats.detections.read_yolo`, for video frames, counts from
1). Normalised coordinates are scaled by the frame size (``x = x1 * width``),
as :func:`~dtdata.formats.detections.read_yolo` does.

Example:
    >>> rows = read_labels("A_frame_0027.txt", "yolo-obb", (3840, 2160), ["bus", "car", "truck"])  # doctest: +SKIP
    >>> rows.oriented.shape  # doctest: +SKIP
    (103, 5)
"""

from __future__ import annotations

from collections.abc import Collection, Mapping, Sequence
from pathlib import Path

import numpy as np

from dtdata.boxes import corners_to_oriented, oriented_to_corners
from dtdata.errors import InputError, OutputError
from dtdata.formats.detections import (
    BoxRows,
    _class_name,
    _fields,
    _frame_of_file,
    _lines,
    _yolo_rows,
    read_mot,
)
from dtdata.types import Detections

__all__ = [
    "LABEL_FORMATS",
    "read_labels",
    "read_yolo_obb",
    "read_dota",
    "image_label_pairs",
    "yolo_obb_lines",
    "write_yolo_obb",
]

#: Format names accepted by :func:`read_labels`.
LABEL_FORMATS = ("yolo", "yolo-obb", "dota", "cvat-images", "cvat-video", "mot")
#: How far (as a share of the frame) a normalised corner may lie outside [0, 1].
NORMALISED_SLACK = 0.01
#: The smallest area (px²) of an oriented box.
MIN_AREA_PX2 = 1.0
#: File name endings of images, for :func:`image_label_pairs`.
IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".bmp", ".tif", ".tiff")

_OBB_WHAT = "class x1 y1 x2 y2 x3 y3 x4 y4 [conf], normalised to [0, 1]"
_DOTA_WHAT = "x1 y1 x2 y2 x3 y3 x4 y4 classname [difficult], in pixels"


def _label_files(path: Path, what: str) -> list[tuple[Path, int]]:
    """Files and their frames: a single file is frame 0, a folder's files are numbered by name."""
    if not path.is_dir():
        return [(path, 0)]
    files = sorted(path.glob("*.txt"))
    if not files:
        raise InputError(f"{path}: no .txt files; expected {what} files <name>_<frame>.txt")
    return [(f, _frame_of_file(f, 0, f"{what} files")) for f in files]


def _check_quad(file: Path, n: int, quad: np.ndarray) -> None:
    """Refuse corners that repeat or enclose less than :data:`MIN_AREA_PX2`."""
    gaps = np.hypot(*(quad[:, None, :] - quad[None, :, :]).transpose(2, 0, 1))
    i, j = np.triu_indices(4, 1)
    same = np.flatnonzero(gaps[i, j] < 1e-3)
    if len(same):
        raise InputError(
            f"{file}: line {n}: degenerate box: corners {i[same[0]] + 1} and {j[same[0]] + 1} coincide; expected four distinct corners"
        )
    x, y = quad[:, 0], quad[:, 1]
    area = 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))
    if area < MIN_AREA_PX2:
        raise InputError(
            f"{file}: line {n}: degenerate box: its corners enclose {area:.3g} px²; expected at least {MIN_AREA_PX2:g} px²"
        )


def _rows(
    frames: list[int],
    quads: list[np.ndarray],
    scores: list[float],
    labels: list[str],
    source: str,
    ignore: list[bool] | None = None,
) -> BoxRows:
    q = np.asarray(quads, np.float64).reshape(-1, 4, 2)
    boxes = np.concatenate([q.min(axis=1), q.max(axis=1)], axis=1)
    return BoxRows.from_lists(
        frames, [-1] * len(frames), boxes, scores, labels, source, oriented=corners_to_oriented(q), ignore=ignore
    )


def read_yolo_obb(
    path: str | Path, frame_size: tuple[int, int], class_names: Mapping[int, str] | None = None
) -> BoxRows:
    """Ultralytics YOLO OBB txt: ``class x1 y1 x2 y2 x3 y3 x4 y4 [conf]`` lines, normalised.

    Args:
        path: One file (frame 0) or a folder of per-image files (frame = the
            trailing number of the name).
        frame_size: ``(width, height)`` in pixels.
        class_names: Numeric class -> name (default: ``class<k>``; a class
            missing from a given mapping is an error).

    Raises:
        InputError: A line with another number of values, a corner outside
            [-0.01, 1.01], a confidence outside [0, 1], a degenerate box
            (repeated corners, under 1 px²) or an unnamed class; naming file and line.

    Example:
        >>> rows = read_yolo_obb("A_frame_0027.txt", (3840, 2160), {0: "bus", 1: "car", 2: "truck"})  # doctest: +SKIP
    """
    path = Path(path)
    w, h = frame_size
    lo, hi = -NORMALISED_SLACK, 1 + NORMALISED_SLACK
    f, q, s, lab = [], [], [], []
    for file, frame in _label_files(path, "YOLO OBB"):
        for n, line in _lines(file):
            count = len(line.split())
            if count not in (9, 10):
                raise InputError(f"{file}: line {n}: expected 9 or 10 values ({_OBB_WHAT}), got {count}: {line.strip()!r}")
            v = _fields(file, n, line, None, 9, _OBB_WHAT)
            xy = np.asarray(v[1:9]).reshape(4, 2)
            if (xy < lo).any() or (xy > hi).any():
                raise InputError(
                    f"{file}: line {n}: corner outside the frame: expected normalised coordinates in [{lo:g}, {hi:g}], got {line.strip()!r}"
                )
            conf = v[9] if len(v) > 9 else 1.0
            if not 0 <= conf <= 1:
                raise InputError(f"{file}: line {n}: confidence {conf:g} is not in [0, 1]")
            quad = xy * [w, h]
            _check_quad(file, n, quad)
            lab.append(_class_name(file, n, v[0], class_names))
            f.append(frame)
            q.append(quad)
            s.append(conf)
    return _rows(f, q, s, lab, str(path))


def read_dota(path: str | Path, names: Collection[str] | None = None) -> BoxRows:
    """DOTA txt: ``x1 y1 x2 y2 x3 y3 x4 y4 classname [difficult]`` lines in pixels.

    Header lines ``imagesource:...`` and ``gsd:...`` are skipped. Boxes
    marked difficult (1) are kept and flagged in ``BoxRows.ignore``.

    Args:
        path: One file (frame 0) or a folder of per-image files (``P0001.txt``
            is frame 1).
        names: The class names allowed (default: any).

    Raises:
        InputError: A malformed line, a degenerate box or a class not in
            ``names``, naming file and line.

    Example:
        >>> rows = read_dota("P0001.txt")  # doctest: +SKIP
        >>> rows.ignore.sum()  # doctest: +SKIP
        2
    """
    path = Path(path)
    f, q, s, lab, ign = [], [], [], [], []
    for file, frame in _label_files(path, "DOTA"):
        for n, line in _lines(file):
            head = line.strip().lower()
            if head.startswith(("imagesource:", "gsd:")):
                continue
            parts = line.split()
            if len(parts) not in (9, 10):
                raise InputError(f"{file}: line {n}: expected 9 or 10 values ({_DOTA_WHAT}), got {len(parts)}: {line.strip()!r}")
            v = _fields(file, n, " ".join(parts[:8]), None, 8, _DOTA_WHAT)
            difficult = parts[9] if len(parts) > 9 else "0"
            if difficult not in ("0", "1"):
                raise InputError(f"{file}: line {n}: difficult is {difficult!r}; expected 0 or 1")
            name = parts[8]
            if names is not None and name not in names:
                raise InputError(f"{file}: line {n}: class {name!r} is not in --names ({', '.join(names)})")
            quad = np.asarray(v, np.float64).reshape(4, 2)
            _check_quad(file, n, quad)
            f.append(frame)
            q.append(quad)
            s.append(1.0)
            lab.append(name)
            ign.append(difficult == "1")
    return _rows(f, q, s, lab, str(path), ign)


def _names_map(names: Sequence[str] | Mapping[int, str] | None, first: int) -> dict[int, str] | None:
    if names is None:
        return None
    if isinstance(names, Mapping):
        return {int(k): str(v) for k, v in names.items()}
    return {k + first: str(n) for k, n in enumerate(names)}


def read_labels(
    path: str | Path,
    fmt: str,
    frame_size: tuple[int, int] | None = None,
    names: Sequence[str] | Mapping[int, str] | None = None,
) -> BoxRows:
    """Read training labels in one of :data:`LABEL_FORMATS`.

    Args:
        path: A label file, or a folder of per-image files (``yolo``,
            ``yolo-obb``, ``dota``).
        fmt: ``yolo``, ``yolo-obb``, ``dota``, ``cvat-images``, ``cvat-video`` or ``mot``.
        frame_size: ``(width, height)`` in pixels; needed by ``yolo`` and ``yolo-obb``.
        names: Class names: a list names YOLO classes 0, 1, ... and MOT
            classes 1, 2, ...; a mapping names them by number. For ``dota``
            and CVAT, the names allowed. A class without a name is an error.

    Raises:
        InputError: An unknown format, a missing file or a malformed line.

    Example:
        >>> rows = read_labels("labels/", "yolo-obb", (3840, 2160), ["bus", "car", "truck"])  # doctest: +SKIP
    """
    path = Path(path)
    if fmt not in LABEL_FORMATS:
        raise InputError(f"{path}: unknown label format {fmt!r}; expected one of: {', '.join(LABEL_FORMATS)}")
    if not path.exists():
        raise InputError(f"{path}: {fmt} labels not found")
    if fmt in ("yolo", "yolo-obb"):
        if frame_size is None:
            raise InputError(f"{path}: YOLO boxes are normalised; the frame size is needed to read them")
        if fmt == "yolo":
            return _yolo_rows(_label_files(path, "YOLO"), frame_size, _names_map(names, 0), str(path))
        return read_yolo_obb(path, frame_size, _names_map(names, 0))
    if fmt == "mot":
        return read_mot(path, _names_map(names, 1))
    allowed = None if names is None else list(names.values() if isinstance(names, Mapping) else names)
    if fmt == "dota":
        return read_dota(path, allowed)
    from dtdata.formats.cvat import read_cvat_images, read_cvat_video

    rows = read_cvat_images(path) if fmt == "cvat-images" else read_cvat_video(path)
    if allowed is not None:
        bad = next((str(x) for x in rows.labels if str(x) not in allowed), None)
        if bad is not None:
            raise InputError(f"{path}: label {bad!r} is not in --names ({', '.join(allowed)})")
    return rows


def image_label_pairs(folder: str | Path) -> list[tuple[Path, Path]]:
    """Images (jpg, png, bmp, tif) and their labels: the ``.txt`` of the same name.

    The labels lie beside the images, or, in the Ultralytics layout, in a
    ``labels/`` folder beside ``images/`` (``images/train/a.jpg`` pairs with
    ``labels/train/a.txt``); ``folder`` is then the dataset folder or its
    ``images/``. Images without a label are left out.

    Raises:
        InputError: ``folder`` is not a folder, or no image has a label.

    Example:
        >>> image_label_pairs("datasets/drift")  # doctest: +SKIP
        [(PosixPath('datasets/drift/images/A_frame_0000.jpg'), PosixPath('datasets/drift/labels/A_frame_0000.txt')), ...]
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(f"{folder}: not a folder; expected a folder of images and .txt labels")
    if (folder / "images").is_dir() and (folder / "labels").is_dir():
        images, labels = folder / "images", folder / "labels"
    elif folder.name == "images" and (folder.parent / "labels").is_dir():
        images, labels = folder, folder.parent / "labels"
    else:
        images = labels = folder
    pairs = []
    found = images.rglob("*") if images is not labels else images.glob("*")
    for img in sorted(found):
        if img.suffix.lower() not in IMAGE_SUFFIXES or not img.is_file():
            continue
        label = (labels / img.relative_to(images)).with_suffix(".txt")
        if label.is_file():
            pairs.append((img, label))
    if not pairs:
        raise InputError(f"{folder}: no labelled images; expected image files with a .txt label of the same name")
    return pairs


def _ids(names: Sequence[str] | Mapping[int, str]) -> dict[str, int]:
    named = names.items() if isinstance(names, Mapping) else enumerate(names)
    return {str(n): int(k) for k, n in named}


def yolo_obb_lines(
    boxes: Detections | BoxRows, frame_size: tuple[int, int], names: Sequence[str] | Mapping[int, str]
) -> list[str]:
    """One frame's boxes as YOLO OBB lines ``class x1 y1 x2 y2 x3 y3 x4 y4 conf``, normalised.

    Oriented boxes are written as they are; axis-aligned ones (no
    ``oriented``) as their four corners. Corners outside the frame are moved
    onto its edge. Classes are numbered by ``names`` (a list: class 0, 1, ...).

    Raises:
        ValueError: Boxes of several frames, boxes without class names, or a
            class not in ``names``.

    Example:
        >>> d = Detections(frame=0, boxes=np.array([[0.0, 0, 20, 10]]), scores=np.array([0.5]),
        ...                labels=np.array(["car"], object))
        >>> yolo_obb_lines(d, (100, 50), ["bus", "car"])
        ['1 0.000000 0.000000 0.200000 0.000000 0.200000 0.200000 0.000000 0.200000 0.500000']
    """
    if isinstance(boxes, BoxRows) and len(np.unique(boxes.frame)) > 1:
        raise ValueError(f"{boxes.source}: boxes of {len(np.unique(boxes.frame))} frames; a YOLO OBB file holds one frame")
    if boxes.labels is None:
        raise ValueError("YOLO OBB lines need class names: the boxes have no labels")
    ids = _ids(names)
    missing = sorted({str(x) for x in boxes.labels} - set(ids))
    if missing:
        raise ValueError(f"class {missing[0]!r} is not in the names ({', '.join(ids)})")
    if boxes.oriented is not None:
        corners = oriented_to_corners(boxes.oriented)
    else:
        b = np.asarray(boxes.boxes, np.float64).reshape(-1, 4)
        corners = np.stack([b[:, [0, 1]], b[:, [2, 1]], b[:, [2, 3]], b[:, [0, 3]]], 1)
    w, h = frame_size
    norm = np.clip(corners / [w, h], 0.0, 1.0).reshape(-1, 8)
    return [
        f"{ids[str(lab)]} " + " ".join(f"{v:.6f}" for v in row) + f" {float(score):.6f}"
        for lab, row, score in zip(boxes.labels, norm, boxes.scores, strict=True)
    ]


def write_yolo_obb(
    path: str | Path,
    boxes: Detections | BoxRows,
    frame_size: tuple[int, int],
    names: Sequence[str] | Mapping[int, str],
) -> None:
    """Write one frame's boxes to ``path`` as YOLO OBB lines (:func:`yolo_obb_lines`), whole or not at all.

    One file per frame is the caller's part (``<name>_<frame>.txt``).

    Raises:
        ValueError: As :func:`yolo_obb_lines`.
        OutputError: The file cannot be written.

    Example:
        >>> write_yolo_obb("labels/A_frame_0027.txt", detections, (3840, 2160), ["bus", "car", "truck"])  # doctest: +SKIP
    """
    from dtdata.building.output import write_text_atomic

    lines = yolo_obb_lines(boxes, frame_size, names)
    path = Path(path)
    try:
        write_text_atomic(path, "".join(line + "\n" for line in lines))
    except OSError as exc:
        raise OutputError(f"{path}: cannot write the YOLO OBB labels: {exc.strerror or exc}") from None
