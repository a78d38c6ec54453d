"""CVAT exports: "CVAT for video 1.1" and "CVAT for images 1.1" XML, and "MOT 1.1".

CVAT for video 1.1 holds ``<track id label>`` elements with one ``<box
frame xtl ytl xbr ybr outside ...>`` per keyframe (and, with interpolation
on export, per frame); boxes with ``outside="1"`` mark where a track ends and
are skipped. Frames are 0-based. CVAT for images 1.1 holds ``<image id name
width height>`` elements with ``<box label xtl ytl xbr ybr>`` and ``<polygon
label points="x,y;x,y;...">``: the image id is the frame, and they are
detections without a track id (either reader reads both kinds of element).

A box's ``rotation`` attribute (degrees, clockwise on screen, about the box
centre) makes it an oriented box, and a polygon gives the smallest rotated
rectangle around it (its ``boxes`` row is the polygon's axis-aligned hull).
When a file has either, ``BoxRows.oriented`` holds every row's oriented
box, the unrotated ones at angle 0 or 90.

MOT 1.1 is a folder (or its zip) with ``gt/gt.txt`` (``frame, id, left,
top, width, height, not_ignored, class, visibility``, 1-based frames) and
``gt/labels.txt`` (one label per line; class ``k`` is line ``k``).

Example:
    >>> rows = read_cvat_video("annotations.xml")  # doctest: +SKIP
"""

from __future__ import annotations

import io
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np

from dtdata.boxes import corners_to_oriented, oriented_to_axis, wrap_angle
from dtdata.errors import InputError
from dtdata.formats.detections import BoxRows, _fields

__all__ = ["read_cvat_video", "read_cvat_images", "read_cvat_mot"]


def _float(path: Path, el: ET.Element, key: str, where: str) -> float:
    raw = el.get(key)
    if raw is None:
        raise InputError(f"{path}: {where}: missing attribute {key!r}")
    try:
        return float(raw)
    except ValueError:
        raise InputError(f"{path}: {where}: {key}={raw!r} is not a number") from None


class _Shapes:
    """Rows gathered from a CVAT XML file, with each row's oriented box."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.f: list[int] = []
        self.t: list[int] = []
        self.b: list[list[float]] = []
        self.o: list[list[float]] = []
        self.lab: list[str] = []
        self.turned = False  # a rotation attribute or a polygon was seen

    def box(self, el: ET.Element, frame: int, tid: int, label: str, where: str) -> None:
        path = self.path
        x1, y1 = _float(path, el, "xtl", where), _float(path, el, "ytl", where)
        x2, y2 = _float(path, el, "xbr", where), _float(path, el, "ybr", where)
        if x2 <= x1 or y2 <= y1:
            raise InputError(f"{path}: {where}: expected xbr > xtl and ybr > ytl")
        w, h = x2 - x1, y2 - y1
        angle = 0.0
        if el.get("rotation") is not None:
            angle = _float(path, el, "rotation", where)
            self.turned = True
        long_side = 0.0 if w >= h else 90.0
        o = [(x1 + x2) / 2, (y1 + y2) / 2, max(w, h), min(w, h), float(wrap_angle(angle + long_side))]
        self._add(frame, tid, label, oriented_to_axis(np.array(o))[0].tolist() if angle else [x1, y1, x2, y2], o)

    def polygon(self, el: ET.Element, frame: int, tid: int, label: str, where: str) -> None:
        raw = el.get("points")
        if raw is None:
            raise InputError(f"{self.path}: {where}: missing attribute 'points'")
        try:
            pts = np.array([[float(v) for v in p.split(",")] for p in raw.strip().split(";")], np.float64)
        except ValueError:
            pts = np.zeros((0, 3))
        if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 3 or not np.isfinite(pts).all():
            raise InputError(f"{self.path}: {where}: points={raw[:60]!r}; expected three or more 'x,y' pairs separated by ';'")
        x, y = pts[:, 0], pts[:, 1]
        area = 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))
        if area < 1.0:
            raise InputError(f"{self.path}: {where}: degenerate polygon of {area:.3g} px²; expected at least 1 px²")
        self.turned = True
        box = [*pts.min(axis=0).tolist(), *pts.max(axis=0).tolist()]
        self._add(frame, tid, label, box, corners_to_oriented(pts[None])[0].tolist())

    def _add(self, frame: int, tid: int, label: str, box: list[float], oriented: list[float]) -> None:
        self.f.append(frame)
        self.t.append(tid)
        self.b.append(box)
        self.o.append(oriented)
        self.lab.append(label)

    def rows(self) -> BoxRows:
        oriented = self.o if self.turned else None
        return BoxRows.from_lists(self.f, self.t, self.b, [1.0] * len(self.f), self.lab, str(self.path), oriented=oriented)


def _read_cvat_xml(path: str | Path, kind: str) -> BoxRows:
    path = Path(path)
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        line = exc.position[0] if exc.position else "?"
        raise InputError(f"{path}: line {line}: not well-formed XML ({exc.msg if hasattr(exc, 'msg') else exc})") from None
    if root.tag != "annotations":
        raise InputError(f"{path}: root element is <{root.tag}>; expected <annotations> ({kind})")
    rows = _Shapes(path)
    for tr in root.iter("track"):
        tid_raw = tr.get("id")
        try:
            tid = int(tid_raw) + 1 if tid_raw is not None else -1
        except ValueError:
            raise InputError(f"{path}: <track id={tid_raw!r}>: expected an integer id") from None
        label = tr.get("label", "unknown")
        for shape in tr:
            if shape.tag not in ("box", "polygon"):
                continue
            where = f"track {tid_raw} {shape.tag} at frame {shape.get('frame')}"
            if shape.get("outside", "0") == "1":
                continue
            frame = int(_float(path, shape, "frame", where))
            if shape.tag == "box":
                rows.box(shape, frame, tid, label, where)
            else:
                rows.polygon(shape, frame, tid, label, where)
    for img in root.iter("image"):
        frame = int(_float(path, img, "id", f"<image name={img.get('name')!r}>"))
        for shape in img:
            if shape.tag not in ("box", "polygon"):
                continue
            where = f"image {frame} {shape.tag}"
            label = shape.get("label", "unknown")
            if shape.tag == "box":
                rows.box(shape, frame, -1, label, where)
            else:
                rows.polygon(shape, frame, -1, label, where)
    return rows.rows()


def read_cvat_video(path: str | Path) -> BoxRows:
    """Read a "CVAT for video 1.1" ``annotations.xml`` (tracks; images' shapes too).

    Example:
        >>> rows = read_cvat_video("annotations.xml")  # doctest: +SKIP
        >>> rows.track_id[:3]  # doctest: +SKIP
        array([1, 1, 2])
    """
    return _read_cvat_xml(path, "CVAT for video 1.1")


def read_cvat_images(path: str | Path) -> BoxRows:
    """Read a "CVAT for images 1.1" ``annotations.xml``: each ``<image id>`` is frame ``id``.

    Example:
        >>> rows = read_cvat_images("annotations.xml")  # doctest: +SKIP
        >>> rows.oriented is None  # doctest: +SKIP
        False
    """
    return _read_cvat_xml(path, "CVAT for images 1.1")


def _mot_files(path: Path) -> tuple[str, str | None, str]:
    """Text of gt.txt, of labels.txt (if any), and a name for messages."""
    if path.is_file() and zipfile.is_zipfile(path):
        with zipfile.ZipFile(path) as z:
            names = z.namelist()
            gt = next((n for n in names if n.endswith("gt/gt.txt") or n == "gt.txt"), None)
            if gt is None:
                raise InputError(f"{path}: no gt/gt.txt inside; expected a CVAT MOT 1.1 export")
            lab = next((n for n in names if n.endswith("labels.txt")), None)
            return (
                z.read(gt).decode("utf-8"),
                z.read(lab).decode("utf-8") if lab else None,
                f"{path}!{gt}",
            )
    gt_path = path / "gt" / "gt.txt" if path.is_dir() else path
    if not gt_path.is_file():
        raise InputError(f"{gt_path}: not found; expected a CVAT MOT 1.1 export (gt/gt.txt)")
    lab_path = gt_path.parent / "labels.txt"
    return (
        gt_path.read_text(encoding="utf-8"),
        lab_path.read_text(encoding="utf-8") if lab_path.is_file() else None,
        str(gt_path),
    )


def read_cvat_mot(path: str | Path) -> BoxRows:
    """Read a CVAT "MOT 1.1" export (folder, zip, or its gt.txt)."""
    path = Path(path)
    text, labels_text, name = _mot_files(path)
    labels = [ln.strip() for ln in (labels_text or "").splitlines() if ln.strip()]
    src = Path(name)
    f, t, b, s, lab = [], [], [], [], []
    what = "frame, id, left, top, width, height, not_ignored, class, visibility"
    for n, line in enumerate(io.StringIO(text).read().splitlines(), start=1):
        if not line.strip():
            continue
        v = _fields(src, n, line, ",", 8, what)
        if v[0] < 1:
            raise InputError(f"{name}: line {n}: frame {v[0]:g} is not a 1-based frame number")
        if v[6] == 0:
            continue
        k = int(v[7])
        if labels and not 1 <= k <= len(labels):
            raise InputError(f"{name}: line {n}: class {k} is not in labels.txt (1 to {len(labels)})")
        f.append(int(v[0]) - 1)
        t.append(int(v[1]))
        b.append([v[2], v[3], v[2] + v[4], v[3] + v[5]])
        s.append(1.0)
        lab.append(labels[k - 1] if labels else f"class{k}")
    return BoxRows.from_lists(f, t, b, s, lab, name)
