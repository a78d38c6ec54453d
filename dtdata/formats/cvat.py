"""CVAT exports: "CVAT for video 1.1" XML and "MOT 1.1".

CVAT for video 1.1 holds ``<track id label>`` elements with one ``<box
frame xtl ytl xbr ybr outside ...>`` per keyframe (and, with interpolation
on export, per frame); boxes with ``outside="1"`` mark where a track ends and
are skipped. Frames are 0-based. Boxes outside tracks (``<image>``
elements) are read as detections without an id.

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

from dtdata.errors import InputError
from dtdata.formats.detections import BoxRows, _fields

__all__ = ["read_cvat_video", "read_cvat_mot"]


def _float(path: Path, el: ET.Element, key: str, where: str) -> float:
    raw = el.get(key)
    if raw is None:
        raise InputError(f"{path}: {where}: missing attribute {key!r}")
    try:
        return float(raw)
    except ValueError:
        raise InputError(f"{path}: {where}: {key}={raw!r} is not a number") from None


def read_cvat_video(path: str | Path) -> BoxRows:
    """Read a "CVAT for video 1.1" ``annotations.xml``."""
    path = Path(path)
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        line = exc.position[0] if exc.position else "?"
        raise InputError(f"{path}: line {line}: not well-formed XML ({exc.msg if hasattr(exc, 'msg') else exc})") from None
    if root.tag != "annotations":
        raise InputError(f"{path}: root element is <{root.tag}>; expected <annotations> (CVAT for video 1.1)")
    f, t, b, s, lab = [], [], [], [], []
    for tr in root.iter("track"):
        tid_raw = tr.get("id")
        try:
            tid = int(tid_raw) + 1 if tid_raw is not None else -1
        except ValueError:
            raise InputError(f"{path}: <track id={tid_raw!r}>: expected an integer id") from None
        label = tr.get("label", "unknown")
        for box in tr.iter("box"):
            where = f"track {tid_raw} box at frame {box.get('frame')}"
            if box.get("outside", "0") == "1":
                continue
            frame = _float(path, box, "frame", where)
            x1, y1 = _float(path, box, "xtl", where), _float(path, box, "ytl", where)
            x2, y2 = _float(path, box, "xbr", where), _float(path, box, "ybr", where)
            if x2 <= x1 or y2 <= y1:
                raise InputError(f"{path}: {where}: expected xbr > xtl and ybr > ytl")
            f.append(int(frame))
            t.append(tid)
            b.append([x1, y1, x2, y2])
            s.append(1.0)
            lab.append(label)
    for img in root.iter("image"):
        frame = int(_float(path, img, "id", f"<image name={img.get('name')!r}>"))
        for box in img.iter("box"):
            where = f"image {frame} box"
            f.append(frame)
            t.append(-1)
            b.append([_float(path, box, k, where) for k in ("xtl", "ytl", "xbr", "ybr")])
            s.append(1.0)
            lab.append(box.get("label", "unknown"))
    return BoxRows.from_lists(f, t, b, s, lab, str(path))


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
