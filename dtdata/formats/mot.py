"""MOTChallenge text files: one ``<recordingId>.txt`` per recording.

Each line is ``frame,id,bb_left,bb_top,bb_width,bb_height,conf,x,y,z``
(MOT16 results layout) with:

- ``frame``: dtdata's frame + 1 (MOTChallenge counts from 1); ``id``: trackId.
- the box in the flight's **reference pixels**, centred on the row's ground
  anchor (``uRef``, ``vRef``), with the width and height of the row's box
  in its own frame (the track's median box size on interpolated rows);
- ``conf``: 1 for rows backed by a detection, 0 for interpolated rows
  (which MOTChallenge ground truth treats as "ignore");
- ``x``, ``y``: the ground position (``xCenter``, ``yCenter``, metres) in
  the MOT "world coordinates" slots, ``z`` = -1.

Example:
    >>> from dtdata.formats._common import export_build
    >>> export_build("build/demo", "mot", "exports/mot")  # doctest: +SKIP
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from dtdata.errors import InputError
from dtdata.formats._common import (
    EXPORT_MARKER,
    Exporter,
    Recording,
    num_stationary,
    ordered,
    read_export,
)

__all__ = ["MotExporter", "COLUMNS", "read_mot"]

COLUMNS = ("frame", "id", "bb_left", "bb_top", "bb_width", "bb_height", "conf", "x", "y", "z")
DECIMALS = 3


def _lines(rec: Recording) -> pd.DataFrame:
    t = rec.tracks.sort_values(["frame", "trackId"], kind="stable").reset_index(drop=True)
    w = pd.to_numeric(t["bboxWidth"], errors="coerce")
    h = pd.to_numeric(t["bboxHeight"], errors="coerce")
    w = w.fillna(w.groupby(t["trackId"]).transform("median")).fillna(0.0).to_numpy(float)
    h = h.fillna(h.groupby(t["trackId"]).transform("median")).fillna(0.0).to_numpy(float)
    u, v = t["uRef"].to_numpy(float), t["vRef"].to_numpy(float)
    interpolated = t["interpolated"].fillna(False).astype(bool).to_numpy()
    return pd.DataFrame(
        {
            "frame": t["frame"].to_numpy(int) + 1,
            "id": t["trackId"].to_numpy(int),
            "bb_left": u - w / 2,
            "bb_top": v - h / 2,
            "bb_width": w,
            "bb_height": h,
            "conf": np.where(interpolated, 0, 1),
            "x": t["xCenter"].to_numpy(float),
            "y": t["yCenter"].to_numpy(float),
            "z": -1,
        },
        columns=list(COLUMNS),
    )


def read_mot(path: Path, frame_rate: float | None = None, recording_id: str | None = None) -> Recording:
    """Read one MOTChallenge txt (10 columns; 6 to 9 accepted) into dtdata tables.

    ``uRef``/``vRef`` are the box centres, ``interpolated`` is ``conf == 0``,
    ``xCenter``/``yCenter`` the x, y columns when they are not -1. Without a
    frame rate, ``time`` is missing.

    Raises:
        InputError: The file is unreadable or has fewer than 6 columns.
    """
    try:
        raw = pd.read_csv(path, header=None)
    except pd.errors.EmptyDataError:  # a recording without tracks
        raw = pd.DataFrame({c: pd.Series(dtype=float) for c in range(len(COLUMNS))})
    except (ValueError, OSError) as exc:
        raise InputError(f"{path}: cannot read as MOTChallenge text: {exc}") from None
    if raw.shape[1] < 6:
        raise InputError(f"{path}: {raw.shape[1]} columns; expected frame,id,bb_left,bb_top,bb_width,bb_height[,...]")
    raw.columns = list(COLUMNS[: raw.shape[1]]) + [f"extra{i}" for i in range(raw.shape[1] - len(COLUMNS))]
    n = len(raw)
    frame = raw["frame"].to_numpy(int) - 1
    col = lambda name: raw[name].to_numpy(float) if name in raw else np.full(n, np.nan)  # noqa: E731
    x, y = col("x"), col("y")
    tracks = {
        "frame": frame,
        "time": frame / frame_rate if frame_rate else np.full(n, np.nan),
        "trackId": raw["id"].to_numpy(int),
        "uRef": col("bb_left") + col("bb_width") / 2,
        "vRef": col("bb_top") + col("bb_height") / 2,
        "xCenter": np.where(x == -1, np.nan, x),
        "yCenter": np.where(y == -1, np.nan, y),
        "interpolated": (col("conf") == 0) if "conf" in raw else np.full(n, np.nan),
    }
    tracks_df = ordered("tracks", tracks, n).sort_values(["trackId", "frame"], kind="stable").reset_index(drop=True)
    g = tracks_df.groupby("trackId")
    ids = np.array(sorted(g.groups), dtype=int)
    meta = {
        "trackId": ids,
        "initialFrame": g["frame"].min().reindex(ids).to_numpy(),
        "finalFrame": g["frame"].max().reindex(ids).to_numpy(),
        "numFrames": g.size().reindex(ids).to_numpy(),
        "class": np.full(ids.size, "unknown", dtype=object),
    }
    rid = recording_id or path.stem
    num_frames = int(frame.max()) + 1 if n else 0
    rec = {"recordingId": [rid], "frameRate": [frame_rate], "numFrames": [num_frames], "numTracks": [ids.size]}
    return Recording(rid, tracks_df, ordered("tracksMeta", meta, ids.size), ordered("recordingMeta", rec, 1))


class MotExporter(Exporter):
    """MOTChallenge: ``<recordingId>.txt`` per recording, boxes in reference pixels."""

    name = "mot"
    summary = "MOTChallenge txt: 1-based frames, boxes in reference pixels, ground x/y as world"

    def write(self, recordings: Sequence[Recording], folder: Path) -> list[Path]:
        """Write one ``<recordingId>.txt`` per recording (no header)."""
        written, index = [], []
        for rec in recordings:
            path = folder / f"{rec.recording_id}.txt"
            _lines(rec).to_csv(path, header=False, index=False, float_format=f"%.{DECIMALS}f", lineterminator="\n")
            written.append(path)
            index.append(
                {
                    "file": path.name,
                    "recordingId": rec.recording_id,
                    "frameRate": rec.frame_rate,
                    "numStationaryVehicles": num_stationary(rec),
                }
            )
        (folder / EXPORT_MARKER).write_text(json.dumps({"recordings": index}, indent=2) + "\n", encoding="utf-8")
        return written

    def read(self, folder: str | Path) -> list[Recording]:
        """Read every ``*.txt`` of a folder; frame rates come from ``export.json`` when present."""
        folder = Path(folder)
        files = sorted(folder.glob("*.txt"))
        if not files:
            raise InputError(f"{folder}: no *.txt files; expected MOTChallenge text files")
        index = {e["file"]: e for e in read_export(folder).get("recordings", [])}
        return [
            read_mot(f, index.get(f.name, {}).get("frameRate"), index.get(f.name, {}).get("recordingId"))
            for f in files
        ]
