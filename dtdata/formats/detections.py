"""Detections and tracks that other tools wrote: MOTChallenge, VisDrone-MOT, YOLO txt.

:class:`BoxRows` is what these readers and those of :mod:`dtdata.formats.cvat`
and :mod:`dtdata.formats.labels` (YOLO OBB, DOTA) return: 0-based frame
numbers, track ids (``-1`` where a file has none), boxes ``x1, y1, x2, y2``
in pixels, scores and class names, and, for oriented formats, the oriented
boxes. :func:`read_boxes` picks the reader by format name.

Example:
    >>> rows = read_boxes("gt.txt", "mot")  # doctest: +SKIP
    >>> rows.frames()[:3]  # doctest: +SKIP
    array([0, 1, 2])
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dtdata.errors import InputError
from dtdata.types import Detections

__all__ = ["BoxRows", "read_boxes", "read_mot", "read_visdrone", "read_yolo", "FORMATS"]

#: Format names accepted by :func:`read_boxes`.
FORMATS = ("mot", "visdrone", "yolo", "yolo-obb", "dota", "cvat-video", "cvat-images", "cvat-mot")


@dataclass(frozen=True)
class BoxRows:
    """Boxes of many frames.

    Attributes:
        frame: (N,) 0-based frame numbers.
        track_id: (N,) track ids; -1 where the file has none.
        boxes: (N, 4) ``x1, y1, x2, y2`` in pixels (for an oriented box, its
            axis-aligned hull).
        scores: (N,) confidence (1 where the file has none).
        labels: (N,) class names (``unknown`` where the file has none).
        source: The file they were read from.
        oriented: Optional (N, 5) oriented boxes ``cx, cy, length, width,
            angle`` in pixels and degrees, as :attr:`dtdata.types.Detections.oriented`
            (``length >= width``, the long side's angle from +x in (-90, 90],
            y down); None where the format has only axis-aligned boxes.
        ignore: Optional (N,) bool: boxes the file marks as not to be scored
            (DOTA's ``difficult``); evaluation neither misses them nor counts
            a detection on them as false.
    """

    frame: np.ndarray
    track_id: np.ndarray
    boxes: np.ndarray
    scores: np.ndarray
    labels: np.ndarray
    source: str = ""
    oriented: np.ndarray | None = None
    ignore: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.frame)

    @classmethod
    def from_lists(
        cls,
        frame: list[int],
        track_id: list[int],
        boxes: list[list[float]],
        scores: list[float],
        labels: list[str],
        source: str,
        oriented: list[list[float]] | np.ndarray | None = None,
        ignore: list[bool] | np.ndarray | None = None,
    ) -> BoxRows:
        """Build from Python lists, sorted by frame then track id (``oriented`` and ``ignore`` alike).

        Example:
            >>> rows = BoxRows.from_lists([1, 0], [-1, -1], [[0, 0, 2, 1], [5, 5, 6, 6]], [1, 1],
            ...                           ["car", "bus"], "x.txt", oriented=[[1, 0.5, 2, 1, 0], [5.5, 5.5, 1, 1, 0]])
            >>> rows.labels.tolist(), rows.oriented[:, 0].tolist()
            (['bus', 'car'], [5.5, 1.0])
        """
        f = np.asarray(frame, np.int64)
        t = np.asarray(track_id, np.int64)
        order = np.lexsort((t, f))
        return cls(
            frame=f[order],
            track_id=t[order],
            boxes=np.asarray(boxes, np.float64).reshape(-1, 4)[order],
            scores=np.asarray(scores, np.float64)[order],
            labels=np.asarray(labels, dtype=object)[order],
            source=source,
            oriented=None if oriented is None else np.asarray(oriented, np.float64).reshape(-1, 5)[order],
            ignore=None if ignore is None else np.asarray(ignore, bool).reshape(-1)[order],
        )

    def frames(self) -> np.ndarray:
        """The frame numbers that have boxes, sorted."""
        return np.unique(self.frame)

    def by_frame(self) -> dict[int, np.ndarray]:
        """Row indices of each frame."""
        if not len(self.frame):
            return {}
        cuts = np.flatnonzero(np.diff(self.frame)) + 1
        groups = np.split(np.arange(len(self.frame)), cuts)
        return {int(self.frame[g[0]]): g for g in groups}

    def detections(self, frame: int, rows: np.ndarray | None, space: str = "frame") -> Detections:
        """The boxes of one frame as :class:`~dtdata.types.Detections` (oriented boxes included)."""
        if rows is None or len(rows) == 0:
            return Detections.empty(frame, space=space)
        return Detections(
            frame=frame,
            boxes=self.boxes[rows],
            scores=self.scores[rows],
            space=space,
            oriented=None if self.oriented is None else self.oriented[rows],
            labels=self.labels[rows],
        )


def read_boxes(
    path: str | Path,
    fmt: str,
    frame_size: tuple[int, int] | None = None,
    class_names: Mapping[int, str] | None = None,
) -> BoxRows:
    """Read detections or tracks in one of :data:`FORMATS`.

    Args:
        path: The file (or, for ``yolo``, ``yolo-obb`` and ``dota``, a folder
            of per-frame files; for ``cvat-mot``, the export folder, its zip,
            or its ``gt.txt``).
        fmt: ``mot``, ``visdrone``, ``yolo``, ``yolo-obb``, ``dota``,
            ``cvat-video``, ``cvat-images`` or ``cvat-mot``.
        frame_size: ``(width, height)`` in pixels; needed by ``yolo`` and
            ``yolo-obb``, whose boxes are normalised.
        class_names: Numeric class -> name, for ``mot``, ``yolo`` and
            ``yolo-obb`` (a YOLO class missing from it is an error).

    Raises:
        InputError: Missing file, or a malformed row (naming file and line).

    Example:
        >>> rows = read_boxes("labels/", "yolo-obb", (3840, 2160), {0: "bus", 1: "car"})  # doctest: +SKIP
        >>> rows.oriented[:1]  # doctest: +SKIP
        array([[ 48.8, 1102.3, 50.9, 22.6, 0.]])
    """
    path = Path(path)
    if not path.exists():
        raise InputError(f"{path}: {fmt} file not found")
    if fmt == "mot":
        return read_mot(path, class_names)
    if fmt == "visdrone":
        return read_visdrone(path)
    if fmt in ("yolo", "yolo-obb"):
        if frame_size is None:
            raise InputError(f"{path}: YOLO boxes are normalised; the frame size is needed to read them")
        if fmt == "yolo":
            return read_yolo(path, frame_size, class_names)
        from dtdata.formats.labels import read_yolo_obb

        return read_yolo_obb(path, frame_size, class_names)
    if fmt == "dota":
        from dtdata.formats.labels import read_dota

        return read_dota(path)
    if fmt in ("cvat-video", "cvat-images"):
        from dtdata.formats.cvat import read_cvat_images, read_cvat_video

        return read_cvat_video(path) if fmt == "cvat-video" else read_cvat_images(path)
    if fmt == "cvat-mot":
        from dtdata.formats.cvat import read_cvat_mot

        return read_cvat_mot(path)
    raise InputError(f"{path}: unknown box format {fmt!r}; expected one of: {', '.join(FORMATS)}")


# -- text readers -------------------------------------------------------------------

#: dtdata's own numeric classes (``gt.txt`` of ``dtdata synth``), the default for ``mot``.
DTDATA_CLASS_IDS = {1: "car", 2: "van", 3: "truck", 4: "bus", 5: "motorcycle"}
#: VisDrone categories -> dataset classes; the others (ignored regions,
#: tricycles, "others") are skipped.
VISDRONE_CLASSES = {
    1: "person",
    2: "person",
    3: "bicycle",
    4: "car",
    5: "van",
    6: "truck",
    9: "bus",
    10: "motorcycle",
}


def _fields(path: Path, lineno: int, line: str, sep: str | None, need: int, what: str) -> list[float]:
    parts = [p for p in (line.split(sep) if sep else line.split())]
    parts = [p.strip() for p in parts]
    if parts and parts[-1] == "":
        parts = parts[:-1]
    if len(parts) < need:
        raise InputError(
            f"{path}: line {lineno}: expected at least {need} values ({what}), got {len(parts)}: {line.strip()!r}"
        )
    try:
        vals = [float(p) for p in parts]
    except ValueError:
        bad = next(p for p in parts if not _is_number(p))
        raise InputError(
            f"{path}: line {lineno}: {bad!r} is not a number; expected {what}"
        ) from None
    if not all(np.isfinite(vals)):
        raise InputError(f"{path}: line {lineno}: expected finite numbers ({what}), got {line.strip()!r}")
    return vals


def _is_number(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


def _lines(path: Path) -> list[tuple[int, str]]:
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise InputError(f"{path}: not a UTF-8 text file") from None
    except OSError as exc:
        raise InputError(f"{path}: cannot read: {exc.strerror}") from None
    return [(i + 1, ln) for i, ln in enumerate(text.splitlines()) if ln.strip() and not ln.lstrip().startswith("#")]


def read_mot(path: str | Path, class_names: Mapping[int, str] | None = None) -> BoxRows:
    """MOTChallenge txt: ``frame, id, bb_left, bb_top, bb_width, bb_height, conf[, class, visibility]``.

    Frames are 1-based in the file and 0-based in the result. ``id`` is -1
    in detection files. The optional 8th column is a numeric class, named
    with ``class_names`` (default: dtdata's own ids, 1 car ... 5 motorcycle).
    Ground-truth rows whose ``conf`` is 0 (MOT's "ignore this box") are skipped.

    Example:
        >>> rows = read_mot("gt.txt")  # doctest: +SKIP
    """
    path = Path(path)
    names = dict(class_names or DTDATA_CLASS_IDS)
    f, t, b, s, lab = [], [], [], [], []
    what = "frame, id, bb_left, bb_top, bb_width, bb_height, conf"
    for n, line in _lines(path):
        v = _fields(path, n, line, ",", 6, what)
        if v[0] < 1 or v[0] != int(v[0]):
            raise InputError(f"{path}: line {n}: frame {v[0]:g} is not a 1-based frame number")
        if v[4] <= 0 or v[5] <= 0:
            raise InputError(f"{path}: line {n}: box width and height must be > 0, got {v[4]:g} x {v[5]:g}")
        conf = v[6] if len(v) > 6 else 1.0
        if len(v) > 7 and v[1] >= 0 and conf == 0:
            continue
        f.append(int(v[0]) - 1)
        t.append(int(v[1]))
        b.append([v[2], v[3], v[2] + v[4], v[3] + v[5]])
        s.append(min(max(conf, 0.0), 1.0) if conf >= 0 else 1.0)
        lab.append(names.get(int(v[7]), "unknown") if len(v) > 7 else "unknown")
    return BoxRows.from_lists(f, t, b, s, lab, str(path))


def read_visdrone(path: str | Path) -> BoxRows:
    """VisDrone-MOT txt: ``frame, id, left, top, width, height, score, category, truncation, occlusion``.

    Frames are 1-based. Categories become dataset classes with
    :data:`VISDRONE_CLASSES`; ignored regions (0), tricycles (7, 8) and
    "others" (11) are skipped.
    """
    path = Path(path)
    f, t, b, s, lab = [], [], [], [], []
    what = "frame, id, left, top, width, height, score, category"
    for n, line in _lines(path):
        v = _fields(path, n, line, ",", 8, what)
        if v[0] < 1 or v[0] != int(v[0]):
            raise InputError(f"{path}: line {n}: frame {v[0]:g} is not a 1-based frame number")
        cat = int(v[7])
        if not 0 <= cat <= 11:
            raise InputError(f"{path}: line {n}: category {cat} is not a VisDrone category (0 to 11)")
        if cat not in VISDRONE_CLASSES:
            continue
        if v[4] <= 0 or v[5] <= 0:
            raise InputError(f"{path}: line {n}: box width and height must be > 0, got {v[4]:g} x {v[5]:g}")
        f.append(int(v[0]) - 1)
        t.append(int(v[1]))
        b.append([v[2], v[3], v[2] + v[4], v[3] + v[5]])
        s.append(min(max(v[6], 0.0), 1.0))
        lab.append(VISDRONE_CLASSES[cat])
    return BoxRows.from_lists(f, t, b, s, lab, str(path))


def _class_name(path: Path, lineno: int, value: float, names: Mapping[int, str] | None) -> str:
    """The name of a numeric class of a YOLO line: ``names[k]``, or ``class<k>`` when no names are given.

    Raises:
        InputError: The class is not a whole number from 0, or ``names`` lacks it.

    Example:
        >>> _class_name(Path("a.txt"), 3, 1.0, {0: "bus", 1: "car"})
        'car'
        >>> _class_name(Path("a.txt"), 3, 5.0, {0: "bus", 1: "car"})
        Traceback (most recent call last):
        dtdata.errors.InputError: a.txt: line 3: class 5 is not in --names (bus, car)
    """
    if value < 0 or value != int(value):
        raise InputError(f"{path}: line {lineno}: class {value:g} is not a class number (0, 1, 2, ...)")
    k = int(value)
    if names is None:
        return f"class{k}"
    if k not in names:
        known = ", ".join(str(names[i]) for i in sorted(names))
        raise InputError(f"{path}: line {lineno}: class {k} is not in --names ({known})")
    return str(names[k])


def _frame_of_file(file: Path, frame_base: int, what: str = "YOLO per-frame files") -> int:
    """The frame of a per-frame file: the trailing number of its name less ``frame_base``.

    Example:
        >>> _frame_of_file(Path("clip_12.txt"), 1)
        11
    """
    digits = ""
    for ch in reversed(file.stem):
        if not ch.isdigit():
            break
        digits = ch + digits
    if not digits:
        raise InputError(f"{file}: the file name has no frame number; expected {what} <name>_<frame>.txt")
    frame = int(digits) - frame_base
    if frame < 0:
        raise InputError(f"{file}: frame {digits} is before the first frame ({frame_base})")
    return frame


def read_yolo(
    path: str | Path,
    frame_size: tuple[int, int],
    class_names: Mapping[int, str] | None = None,
    frame_base: int = 1,
) -> BoxRows:
    """YOLO per-frame txt: a folder of ``<name>_<frame>.txt`` with ``class cx cy w h [conf]`` lines.

    Coordinates are normalised to [0, 1] by the frame size and scaled by it
    (``x = cx * width``, as :mod:`dtdata.formats.labels` reads YOLO OBB). The
    frame is the trailing number of the file name, counted from
    ``frame_base`` (1, as Ultralytics names the files of a video), so
    ``clip_1.txt`` is frame 0. Classes are named with ``class_names``
    (default: ``class<k>``; a class missing from a given mapping is an error).
    """
    path = Path(path)
    files = sorted(path.glob("*.txt")) if path.is_dir() else [path]
    if not files:
        raise InputError(f"{path}: no .txt files; expected YOLO per-frame files <name>_<frame>.txt")
    return _yolo_rows([(file, _frame_of_file(file, frame_base)) for file in files], frame_size, class_names, str(path))


def _yolo_rows(
    files: list[tuple[Path, int]], frame_size: tuple[int, int], class_names: Mapping[int, str] | None, source: str
) -> BoxRows:
    """The boxes of YOLO txt files, each file with its frame."""
    w, h = frame_size
    f, t, b, s, lab = [], [], [], [], []
    for file, frame in files:
        for n, line in _lines(file):
            v = _fields(file, n, line, None, 5, "class cx cy w h [conf], normalised to [0, 1]")
            cx, cy, bw, bh = v[1:5]
            if not (0 <= cx <= 1 and 0 <= cy <= 1 and 0 < bw <= 1 and 0 < bh <= 1):
                raise InputError(
                    f"{file}: line {n}: expected cx, cy in [0, 1] and w, h in (0, 1] (normalised), got {line.strip()!r}"
                )
            lab.append(_class_name(file, n, v[0], class_names))
            f.append(frame)
            t.append(-1)
            b.append([(cx - bw / 2) * w, (cy - bh / 2) * h, (cx + bw / 2) * w, (cy + bh / 2) * h])
            s.append(v[5] if len(v) > 5 else 1.0)
    return BoxRows.from_lists(f, t, b, s, lab, source)
