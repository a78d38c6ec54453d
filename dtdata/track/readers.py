"""Read tracks for evaluation: MOTChallenge txt, CVAT exports, dtdata tables.

Every reader returns a :class:`TrackRows` table with one row per (frame,
track): ``frame`` (0-based), ``id``, the box ``x1, y1, x2, y2`` in the
frame's pixels (NaN where a source has no boxes), the ground position
``gx, gy`` in metres (NaN where a source has none), ``visibility`` (1 where
unknown) and ``row``, the 1-based line or row in the source file, used in
error messages.

Formats, chosen by :func:`read_tracks` from the path:

- MOTChallenge ``*.txt``: ``frame, id, left, top, width, height, conf, ...``
  with 1-based frames (also CVAT's "MOT 1.1" ``gt/gt.txt``). In
  ground-truth files, rows with ``conf == 0`` are marked "ignore" as the
  MOTChallenge benchmark does.
- CVAT "MOT 1.1" ``*.zip``: the ``gt/gt.txt`` inside it.
- CVAT "CVAT for video 1.1" ``*.xml``: ``<track><box frame= xtl= ...>``,
  0-based frames; boxes with ``outside="1"`` are left out.
- dtdata: a recording folder (``tracks.parquet``) or a ``tracks.parquet`` /
  synthetic ``truth.parquet`` file; 0-based frames, boxes in frame pixels
  (``bboxLeft``...), ground position ``xCenter, yCenter``.

Example:
    >>> rows = read_tracks("gt.txt", role="gt")  # doctest: +SKIP
    >>> rows.df.columns.tolist()  # doctest: +SKIP
    ['frame', 'id', 'x1', 'y1', 'x2', 'y2', 'gx', 'gy', 'visibility', 'ignore', 'row']
"""

from __future__ import annotations

import io
import xml.etree.ElementTree as ET
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq

from dtdata.boxes import xywh_to_xyxy
from dtdata.errors import InputError

__all__ = ["TrackRows", "read_tracks", "read_mot_txt", "read_cvat_xml", "read_dtdata", "rows_from_table", "COLUMNS"]

COLUMNS = ["frame", "id", "x1", "y1", "x2", "y2", "gx", "gy", "visibility", "ignore", "row"]


@dataclass(frozen=True)
class TrackRows:
    """Tracks read from one source, checked.

    Attributes:
        source: The file or folder they came from (used in messages).
        df: Columns :data:`COLUMNS`, sorted by frame then id.
        num_frames: Frames in the recording, when the source says so.
    """

    source: Path
    df: pd.DataFrame
    num_frames: int | None = None

    @classmethod
    def from_tracker(cls, rows: list, source: str | Path = "<tracker>") -> TrackRows:
        """Tracker output rows ``(frame, id, box, score)`` as TrackRows (boxes as given).

        Example:
            >>> import numpy as np
            >>> len(TrackRows.from_tracker([(0, 1, np.array([0, 0, 10, 10.0]), 0.9)]).df)
            1
        """
        n = len(rows)
        f = np.array([r[0] for r in rows], np.int64).reshape(n)
        ids = np.array([r[1] for r in rows], np.int64).reshape(n)
        boxes = np.array([r[2] for r in rows], np.float64).reshape(n, 4)
        return cls(Path(source), _frame(Path(source), f, ids, boxes, None, None, None, np.arange(1, n + 1)))

    @property
    def has_boxes(self) -> bool:
        """True when every row has a pixel box."""
        return bool(len(self.df)) and bool(np.isfinite(self.df[["x1", "y1", "x2", "y2"]].to_numpy()).all())

    @property
    def has_ground(self) -> bool:
        """True when every row has a ground position."""
        return bool(len(self.df)) and bool(np.isfinite(self.df[["gx", "gy"]].to_numpy()).all())


def read_tracks(path: str | Path, role: str = "pred", num_frames: int | None = None) -> TrackRows:
    """Read and check tracks from any supported format (see module docs).

    Args:
        path: A MOTChallenge ``.txt``, CVAT ``.xml`` or ``.zip``, a
            ``.parquet`` table, or a dtdata recording folder.
        role: ``"gt"`` or ``"pred"``; ground truth marks MOT ``conf == 0``
            rows as ignore, predictions keep every row.
        num_frames: Frames in the recording; rows past it are an error.
            Default: what the source itself says, if anything.

    Raises:
        InputError: Unreadable file, unknown format, duplicate (frame, id)
            rows, negative box sizes or frames out of range, naming the file
            and the row.
    """
    path = Path(path)
    if not path.exists():
        raise InputError(f"{path}: tracks file not found")
    suffix = path.suffix.lower()
    if path.is_dir() or suffix == ".parquet":
        rows = read_dtdata(path)
    elif suffix == ".xml":
        rows = read_cvat_xml(path)
    elif suffix == ".zip":
        rows = _read_mot_zip(path, role)
    elif suffix in (".txt", ".csv"):
        rows = read_mot_txt(path, role)
    else:
        raise InputError(
            f"{path}: unknown tracks format {suffix!r}; expected a MOTChallenge .txt, a CVAT .xml "
            "(video 1.1) or .zip (MOT 1.1), a .parquet table or a dtdata recording folder"
        )
    n = num_frames if num_frames is not None else rows.num_frames
    what = "box" if suffix == ".xml" else "row" if path.is_dir() or suffix == ".parquet" else "line"
    check(rows.df, rows.source, n, what)
    return TrackRows(rows.source, rows.df, n)


def _frame(
    source: Path,
    frame: np.ndarray,
    ids: np.ndarray,
    boxes: np.ndarray | None,
    ground: np.ndarray | None,
    visibility: np.ndarray | None,
    ignore: np.ndarray | None,
    row: np.ndarray,
) -> pd.DataFrame:
    n = len(frame)
    boxes = np.full((n, 4), np.nan) if boxes is None else boxes
    ground = np.full((n, 2), np.nan) if ground is None else ground
    df = pd.DataFrame(
        {
            "frame": frame.astype(np.int64),
            "id": ids.astype(np.int64),
            "x1": boxes[:, 0],
            "y1": boxes[:, 1],
            "x2": boxes[:, 2],
            "y2": boxes[:, 3],
            "gx": ground[:, 0],
            "gy": ground[:, 1],
            "visibility": np.ones(n) if visibility is None else visibility.astype(np.float64),
            "ignore": np.zeros(n, bool) if ignore is None else ignore.astype(bool),
            "row": row.astype(np.int64),
        }
    )
    return df.sort_values(["frame", "id"], kind="stable").reset_index(drop=True)


def check(df: pd.DataFrame, source: Path, num_frames: int | None = None, what: str = "row") -> None:
    """Raise InputError on duplicate (frame, id), negative sizes or frames out of range.

    Messages name ``source`` and the source's row (line) numbers.
    """
    problems: list[str] = []
    dup = df.duplicated(["frame", "id"], keep=False)
    if dup.any():
        d = df[dup].sort_values(["frame", "id", "row"])
        first = d.iloc[0]
        same = d[(d.frame == first.frame) & (d.id == first.id)]["row"].tolist()
        problems.append(
            f"{what}s {', '.join(map(str, same))}: duplicate (frame, id) = ({int(first.frame)}, "
            f"{int(first.id)}) ({int(dup.sum())} duplicated rows in all); expected one row per track and frame"
        )
    neg = (df["x2"] < df["x1"]) | (df["y2"] < df["y1"])
    if neg.any():
        r = df[neg].iloc[0]
        problems.append(
            f"{what} {int(r.row)}: negative box size (width {r.x2 - r.x1:g}, height {r.y2 - r.y1:g}) "
            f"({int(neg.sum())} such rows); expected width and height >= 0"
        )
    lo = df["frame"] < 0
    hi = df["frame"] >= num_frames if num_frames is not None else np.zeros(len(df), bool)
    if lo.any() or np.any(hi):
        r = df[lo | hi].iloc[0]
        span = f"0..{num_frames - 1}" if num_frames is not None else ">= 0"
        problems.append(
            f"{what} {int(r.row)}: frame {int(r.frame)} (0-based) out of range; expected {span}"
        )
    if problems:
        raise InputError(f"{source}: " + "\n".join(problems))


# -- MOTChallenge -------------------------------------------------------------


def _parse_mot(text: str, source: Path, role: str) -> pd.DataFrame:
    lines = [(k + 1, ln) for k, ln in enumerate(text.splitlines()) if ln.strip()]
    if not lines:
        return _frame(source, *(np.zeros(0),) * 2, None, None, None, None, np.zeros(0))
    vals: list[list[float]] = []
    for k, ln in lines:
        parts = ln.replace(" ", "").split(",") if "," in ln else ln.split()
        if len(parts) < 6:
            raise InputError(
                f"{source}: line {k}: expected at least 6 comma-separated values "
                f"(frame, id, left, top, width, height), got {len(parts)}"
            )
        try:
            v = [float(x) for x in parts[:10]]
        except ValueError:
            raise InputError(f"{source}: line {k}: expected numbers, got {ln.strip()!r}") from None
        vals.append(v + [np.nan] * (10 - len(v)))
    a = np.array(vals)
    row = np.array([k for k, _ in lines])
    bad = (a[:, 0] != np.round(a[:, 0])) | (a[:, 1] != np.round(a[:, 1]))
    if bad.any():
        raise InputError(f"{source}: line {row[bad][0]}: frame and id must be whole numbers")
    neg = (a[:, 4] < 0) | (a[:, 5] < 0)
    if neg.any():
        k = int(np.argmax(neg))
        raise InputError(
            f"{source}: line {row[k]}: negative box size (width {a[k, 4]:g}, height {a[k, 5]:g}) "
            f"({int(neg.sum())} such lines); expected width and height >= 0"
        )
    boxes = np.stack([a[:, 2], a[:, 3], a[:, 2] + a[:, 4], a[:, 3] + a[:, 5]], 1)
    ignore = (a[:, 6] == 0) if role == "gt" else None
    vis = None
    if role == "gt" and np.isfinite(a[:, 8]).all() and (a[:, 8] >= 0).all() and (a[:, 8] <= 1).all():
        vis = a[:, 8]  # MOT16/17 gt: frame,id,box,conf,class,visibility
    return _frame(source, a[:, 0] - 1, a[:, 1], boxes, None, vis, ignore, row)


def read_mot_txt(path: str | Path, role: str = "pred") -> TrackRows:
    """Read a MOTChallenge text file (1-based frames) into :class:`TrackRows`."""
    path = Path(path)
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: cannot read MOTChallenge file: {exc}") from None
    return TrackRows(path, _parse_mot(text, path, role))


def _read_mot_zip(path: Path, role: str) -> TrackRows:
    try:
        with zipfile.ZipFile(path) as z:
            names = [n for n in z.namelist() if n.endswith("gt/gt.txt") or n == "gt.txt"]
            if not names:
                raise InputError(f"{path}: no gt/gt.txt inside; expected a CVAT 'MOT 1.1' export")
            text = z.read(names[0]).decode("utf-8")
    except zipfile.BadZipFile:
        raise InputError(f"{path}: not a zip file; expected a CVAT 'MOT 1.1' export") from None
    src = Path(f"{path}!{names[0]}")
    return TrackRows(src, _parse_mot(text, src, role))


# -- CVAT for video 1.1 ---------------------------------------------------------


def read_cvat_xml(path: str | Path) -> TrackRows:
    """Read a "CVAT for video 1.1" XML export (0-based frames).

    Every ``<box>`` of every ``<track>`` with ``outside="0"`` becomes a row;
    ``row`` is the box's position in the file (1-based). The number of
    frames comes from ``meta/task/size`` when present.
    """
    path = Path(path)
    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError) as exc:
        raise InputError(f"{path}: not a readable CVAT XML file: {exc}") from None
    if root.tag != "annotations":
        raise InputError(f"{path}: root element <{root.tag}>; expected <annotations> (CVAT for video 1.1)")
    frames, ids, boxes, occluded, rows = [], [], [], [], []
    k = 0
    for track in root.iter("track"):
        try:
            tid = int(track.get("id", ""))
        except ValueError:
            raise InputError(f"{path}: <track id={track.get('id')!r}>: expected an integer id") from None
        for box in track.iter("box"):
            k += 1
            if box.get("outside", "0") == "1":
                continue
            try:
                frames.append(int(box.get("frame", "")))
                boxes.append([float(box.get(a, "")) for a in ("xtl", "ytl", "xbr", "ybr")])
            except ValueError:
                raise InputError(
                    f"{path}: box {k} (track {tid}): expected numeric frame, xtl, ytl, xbr, ybr"
                ) from None
            ids.append(tid)
            occluded.append(box.get("occluded", "0") == "1")
            rows.append(k)
    size = root.find("meta/task/size")
    if size is None:
        size = root.find("meta/job/size")
    n = int(size.text) if size is not None and (size.text or "").strip().isdigit() else None
    b = np.array(boxes, dtype=np.float64).reshape(-1, 4)
    df = _frame(path, np.array(frames), np.array(ids), b, None, None, None, np.array(rows))
    return TrackRows(path, df, n)


# -- dtdata tables ----------------------------------------------------------------


def read_dtdata(path: str | Path) -> TrackRows:
    """Read a dtdata ``tracks.parquet`` (or a recording folder) or a synthetic ``truth.parquet``.

    Boxes are the frame-pixel ``bboxLeft, bboxTop, bboxWidth, bboxHeight``;
    the ground position is ``xCenter, yCenter`` (m). The number of frames
    comes from ``recordingMeta.parquet`` next to ``tracks.parquet`` when it
    is there.
    """
    path = Path(path)
    table = path / "tracks.parquet" if path.is_dir() else path
    if not table.is_file():
        raise InputError(f"{path}: no tracks.parquet in this folder; expected a dtdata recording")
    try:
        df = pq.read_table(table).to_pandas()
    except Exception as exc:  # pyarrow raises several types
        raise InputError(f"{table}: not a readable Parquet table: {exc}") from None
    n = None
    meta = table.parent / "recordingMeta.parquet"
    if meta.is_file():
        rec = pq.read_table(meta, columns=["numFrames"]).to_pandas()
        if len(rec):
            n = int(rec["numFrames"].iloc[0])
    if n is None and table.name == "truth.parquet":
        n = _truth_frames(table)
    return rows_from_table(df, table, n)


def rows_from_table(df: pd.DataFrame, source: str | Path = "<table>", num_frames: int | None = None) -> TrackRows:
    """A dtdata tracks table, or a synthetic flight's truth table, as :class:`TrackRows`.

    Boxes are the frame-pixel ``bboxLeft, bboxTop, bboxWidth, bboxHeight``;
    the ground position is ``xCenter, yCenter`` (m); ``visibility`` is kept
    where the table has it.

    Raises:
        InputError: ``frame`` or ``trackId`` is missing.
    """
    source = Path(source)
    missing = [c for c in ("frame", "trackId") if c not in df.columns]
    if missing:
        raise InputError(f"{source}: missing column(s) {', '.join(missing)}; expected a dtdata tracks table")
    boxes = ground = None
    if {"bboxLeft", "bboxTop", "bboxWidth", "bboxHeight"} <= set(df.columns):
        boxes = xywh_to_xyxy(df[["bboxLeft", "bboxTop", "bboxWidth", "bboxHeight"]].to_numpy(np.float64))
    if {"xCenter", "yCenter"} <= set(df.columns):
        ground = df[["xCenter", "yCenter"]].to_numpy(np.float64)
    vis = df["visibility"].to_numpy(np.float64) if "visibility" in df.columns else None
    out = _frame(
        source, df["frame"].to_numpy(), df["trackId"].to_numpy(), boxes, ground, vis, None, np.arange(1, len(df) + 1)
    )
    return TrackRows(source, out, num_frames)


def _truth_frames(table: Path) -> int | None:
    import json

    md = pq.read_schema(table).metadata or {}
    for key, value in md.items():
        if b"spec" in key:
            try:
                spec = json.loads(value)
                return int(round(float(spec["seconds"]) * float(spec["fps"])))
            except (ValueError, KeyError, TypeError):
                return None
    return None


def mot_lines(df: pd.DataFrame) -> str:
    """MOTChallenge text (1-based frames) of a :data:`COLUMNS` table; used by tests and tools."""
    out = io.StringIO()
    for r in df.itertuples():
        out.write(
            f"{r.frame + 1},{r.id},{r.x1:.3f},{r.y1:.3f},{r.x2 - r.x1:.3f},{r.y2 - r.y1:.3f},1,-1,-1,-1\n"
        )
    return out.getvalue()
