"""The highD layout: three CSV files per recording, ``NN_tracks.csv``,
``NN_tracksMeta.csv`` and ``NN_recordingMeta.csv``.

Conversion rules (see ``docs/exports.md``):

- Recordings are numbered ``01``, ``02``, ... in the build's order; the
  mapping to dtdata recording ids is kept in ``export.json``.
- Frames are 1-based (``frame + 1``); track ids are dtdata's (already 1-based).
- highD's y axis points down (image-like): ``y = -yCenter``, and y velocities
  and accelerations change sign. ``x``, ``y`` are the upper-left corner of
  the vehicle's axis-aligned box, ``width`` its length along x and ``height``
  its width along y (tracksMeta.length, tracksMeta.width; 0 when unknown).
- Missing values: 0 in tracks (neighbour ids, ``laneId``, ``dhw``, ``thw``,
  ``ttc``, ``precedingXVelocity``), -1 for ``minDHW``, ``minTHW``,
  ``minTTC`` and ``speedLimit``.
- ``NN_highway.png`` is the site's picture when one is at hand:
  ``reference.png`` in the recording folder, else the recording's first
  frame decoded from the source video named in ``manifest.json``.

Example:
    >>> from dtdata.formats._common import export_build
    >>> export_build("build/demo", "highd", "exports/highd")  # doctest: +SKIP
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from datetime import date as Date  # noqa: N812
from pathlib import Path

import cv2
import numpy as np
import pandas as pd

from dtdata.errors import InputError, OutputError
from dtdata.formats._common import (
    EXPORT_MARKER,
    Exporter,
    Recording,
    nullable_ids,
    num_stationary,
    ordered,
    read_export,
    reference_image,
    sentinel,
    unsentinel,
    wrap_heading,
    write_csv,
)

__all__ = ["HighdExporter", "TRACKS_COLUMNS", "TRACKS_META_COLUMNS", "RECORDING_META_COLUMNS"]

#: Columns of ``NN_tracks.csv``, in highD's order.
TRACKS_COLUMNS = (
    "frame", "id", "x", "y", "width", "height", "xVelocity", "yVelocity", "xAcceleration",
    "yAcceleration", "frontSightDistance", "backSightDistance", "dhw", "thw", "ttc",
    "precedingXVelocity", "precedingId", "followingId", "leftPrecedingId", "leftAlongsideId",
    "leftFollowingId", "rightPrecedingId", "rightAlongsideId", "rightFollowingId", "laneId",
)  # fmt: skip
#: Columns of ``NN_tracksMeta.csv``, in highD's order.
TRACKS_META_COLUMNS = (
    "id", "width", "height", "initialFrame", "finalFrame", "numFrames", "class",
    "drivingDirection", "traveledDistance", "minXVelocity", "maxXVelocity", "meanXVelocity",
    "minDHW", "minTHW", "minTTC", "numLaneChanges",
)  # fmt: skip
#: Columns of ``NN_recordingMeta.csv``, in highD's order.
RECORDING_META_COLUMNS = (
    "id", "frameRate", "locationId", "speedLimit", "month", "weekDay", "startTime", "duration",
    "totalDrivenDistance", "totalDrivenTime", "numVehicles", "numCars", "numTrucks",
    "upperLaneMarkings", "lowerLaneMarkings",
)  # fmt: skip

NEIGHBOURS = (
    "precedingId", "followingId", "leftPrecedingId", "leftAlongsideId", "leftFollowingId",
    "rightPrecedingId", "rightAlongsideId", "rightFollowingId",
)  # fmt: skip
_WEEKDAYS = ("Mon", "Tue", "Wed", "Thu", "Fri", "Sat", "Sun")
#: Decimals written for floats (1 mm, 1 mm/s, 0.001 s).
DECIMALS = 3
_FLOAT = f"%.{DECIMALS}f"


def _track_sizes(rec: Recording) -> tuple[pd.Series, pd.Series]:
    meta = rec.tracksMeta.set_index("trackId")
    length = pd.to_numeric(meta["length"], errors="coerce").fillna(0.0)
    width = pd.to_numeric(meta["width"], errors="coerce").fillna(0.0)
    return length, width


def driving_direction(rec: Recording) -> pd.Series:
    """tracksMeta.drivingDirection per trackId; from the mean xVelocity where null (1: -x, 2: +x)."""
    meta = rec.tracksMeta.set_index("trackId")
    stated = pd.to_numeric(meta["drivingDirection"], errors="coerce")
    mean_vx = rec.tracks.groupby("trackId")["xVelocity"].mean().reindex(meta.index)
    guess = pd.Series(np.where(mean_vx < 0, 1, 2), index=meta.index)
    return stated.fillna(guess).astype(int)


def preceding_x_velocity(tracks: pd.DataFrame) -> np.ndarray:
    """xVelocity of each row's preceding vehicle in the same frame (NaN when none)."""
    lookup = tracks.set_index(["trackId", "frame"])["xVelocity"]
    pre = nullable_ids(tracks["precedingId"])
    ok = ~np.isnan(pre)
    out = np.full(len(tracks), np.nan)
    if ok.any():
        idx = pd.MultiIndex.from_arrays([pre[ok].astype(int), tracks["frame"].to_numpy()[ok]])
        out[ok] = lookup.reindex(idx).to_numpy(dtype=float)
    return out


def _tracks(rec: Recording) -> pd.DataFrame:
    t = rec.tracks.sort_values(["trackId", "frame"], kind="stable").reset_index(drop=True)
    length, width = _track_sizes(rec)
    L = t["trackId"].map(length).to_numpy(dtype=float)
    W = t["trackId"].map(width).to_numpy(dtype=float)
    x, y = t["xCenter"].to_numpy(float), t["yCenter"].to_numpy(float)
    direction = t["trackId"].map(driving_direction(rec)).to_numpy()
    xmin = float(np.nanmin(x - L / 2)) if len(x) else 0.0
    xmax = float(np.nanmax(x + L / 2)) if len(x) else 0.0
    front = np.where(direction == 2, xmax - (x + L / 2), (x - L / 2) - xmin)
    back = np.where(direction == 2, (x - L / 2) - xmin, xmax - (x + L / 2))
    out = {
        "frame": t["frame"].to_numpy(int) + 1,
        "id": t["trackId"].to_numpy(int),
        "x": x - L / 2,
        "y": -y - W / 2,
        "width": L,
        "height": W,
        "xVelocity": t["xVelocity"].to_numpy(float),
        "yVelocity": -t["yVelocity"].to_numpy(float),
        "xAcceleration": t["xAcceleration"].to_numpy(float),
        "yAcceleration": -t["yAcceleration"].to_numpy(float),
        "frontSightDistance": np.clip(front, 0, None),
        "backSightDistance": np.clip(back, 0, None),
        "dhw": sentinel(t["dhw"], 0.0),
        "thw": sentinel(t["thw"], 0.0),
        "ttc": sentinel(t["ttc"], 0.0),
        "precedingXVelocity": np.nan_to_num(preceding_x_velocity(t), nan=0.0),
    }
    for name in NEIGHBOURS:
        out[name] = sentinel(t[name], 0).astype(int)
    out["laneId"] = sentinel(t["laneId"], 0).astype(int)
    return pd.DataFrame(out, columns=list(TRACKS_COLUMNS))


def _minimum(values: pd.Series) -> np.ndarray:
    return sentinel(values, -1.0)


def _tracks_meta(rec: Recording) -> pd.DataFrame:
    m = rec.tracksMeta.sort_values("trackId").reset_index(drop=True)
    absvx = rec.tracks["xVelocity"].abs().groupby(rec.tracks["trackId"])
    ids = m["trackId"]
    length, width = _track_sizes(rec)
    return pd.DataFrame(
        {
            "id": ids.to_numpy(int),
            "width": ids.map(length).to_numpy(float),
            "height": ids.map(width).to_numpy(float),
            "initialFrame": m["initialFrame"].to_numpy(int) + 1,
            "finalFrame": m["finalFrame"].to_numpy(int) + 1,
            "numFrames": m["numFrames"].to_numpy(int),
            "class": m["class"].astype(str).str.capitalize().to_numpy(),
            "drivingDirection": ids.map(driving_direction(rec)).to_numpy(int),
            "traveledDistance": m["traveledDistance"].to_numpy(float),
            "minXVelocity": ids.map(absvx.min()).to_numpy(float),
            "maxXVelocity": ids.map(absvx.max()).to_numpy(float),
            "meanXVelocity": ids.map(absvx.mean()).to_numpy(float),
            "minDHW": _minimum(m["minDHW"]),
            "minTHW": _minimum(m["minTHW"]),
            "minTTC": _minimum(m["minTTC"]),
            "numLaneChanges": sentinel(m["numLaneChanges"], 0).astype(int),
        },
        columns=list(TRACKS_META_COLUMNS),
    )


def _recording_meta(rec: Recording, number: int) -> pd.DataFrame:
    r = rec.recordingMeta.iloc[0]
    month = weekday = ""
    if isinstance(r.get("date"), str) and re.fullmatch(r"\d{4}-\d{2}-\d{2}", r["date"]):
        day = Date.fromisoformat(r["date"])
        month, weekday = f"{day.month:02d}.{day.year}", _WEEKDAYS[day.weekday()]
    classes = rec.tracksMeta["class"].astype(str).str.capitalize()
    speed_limit = r.get("speedLimit")
    return pd.DataFrame(
        [
            {
                "id": number,
                "frameRate": float(r["frameRate"]),
                "locationId": r.get("locationId") if isinstance(r.get("locationId"), str) else "",
                "speedLimit": -1.0 if speed_limit is None or pd.isna(speed_limit) else float(speed_limit),
                "month": month,
                "weekDay": weekday,
                "startTime": r.get("startTime") if isinstance(r.get("startTime"), str) else "",
                "duration": float(r["duration"]),
                "totalDrivenDistance": float(r["totalDrivenDistance"]),
                "totalDrivenTime": float(r["totalDrivenTime"]),
                "numVehicles": len(rec.tracksMeta),
                "numCars": int((classes == "Car").sum()),
                "numTrucks": int((classes == "Truck").sum()),
                "upperLaneMarkings": "",
                "lowerLaneMarkings": "",
            }
        ],
        columns=list(RECORDING_META_COLUMNS),
    )


class HighdExporter(Exporter):
    """highD: ``NN_tracks.csv``, ``NN_tracksMeta.csv``, ``NN_recordingMeta.csv`` (+ ``NN_highway.png``)."""

    name = "highd"
    summary = "highD three-CSV layout: 1-based frames, box corner, y down, 0/-1 sentinels"

    def write(self, recordings: Sequence[Recording], folder: Path) -> list[Path]:
        """Write each recording as ``NN_*.csv`` files; see the module docstring for the rules."""
        written: list[Path] = []
        index = []
        for number, rec in enumerate(recordings, start=1):
            prefix = f"{number:02d}"
            parts = (
                ("tracks", _tracks(rec)),
                ("tracksMeta", _tracks_meta(rec)),
                ("recordingMeta", _recording_meta(rec, number)),
            )
            for table, df in parts:
                path = folder / f"{prefix}_{table}.csv"
                write_csv(df, path, _FLOAT)
                written.append(path)
            image = reference_image(rec)
            if image is not None:
                target = folder / f"{prefix}_highway.png"
                if not cv2.imwrite(str(target), image):
                    raise OutputError(f"{target}: cannot write the reference image")
                written.append(target)
            r = rec.recordingMeta.iloc[0]
            index.append(
                {
                    "prefix": prefix,
                    "recordingId": rec.recording_id,
                    "datasetName": r.get("datasetName"),
                    "date": r.get("date") if isinstance(r.get("date"), str) else None,
                    "numStationaryVehicles": num_stationary(rec),
                }
            )
        _write_index(folder, index)
        return written

    def read(self, folder: str | Path) -> list[Recording]:
        """Read ``NN_*.csv`` files back into dtdata tables (0-based frames, y up, centres)."""
        folder = Path(folder)
        prefixes = sorted(p.name[: -len("_tracks.csv")] for p in folder.glob("*_tracks.csv"))
        if not prefixes:
            raise InputError(f"{folder}: no *_tracks.csv files; expected a highD data folder")
        index = {e["prefix"]: e for e in read_export(folder).get("recordings", [])}
        return [read_recording(folder, p, index.get(p, {})) for p in prefixes]


def _write_index(folder: Path, index: list[dict]) -> None:
    import json

    (folder / EXPORT_MARKER).write_text(json.dumps({"recordings": index}, indent=2) + "\n", encoding="utf-8")


def _csv(path: Path) -> pd.DataFrame:
    if not path.is_file():
        raise InputError(f"{path}: file not found; expected it next to the other highD files")
    try:
        return pd.read_csv(path, keep_default_na=False, na_values=[""])
    except (ValueError, OSError) as exc:
        raise InputError(f"{path}: cannot read as CSV: {exc}") from None


def _need(df: pd.DataFrame, path: Path, names: Sequence[str]) -> None:
    missing = [n for n in names if n not in df.columns]
    if missing:
        raise InputError(f"{path}: missing column(s) {', '.join(missing)}; run dtdata validate --format highd")


def read_recording(folder: Path, prefix: str, info: dict | None = None) -> Recording:
    """Read one highD recording (``<prefix>_*.csv``) into dtdata tables.

    Raises:
        InputError: A file or a needed column is missing.
    """
    info = info or {}
    paths = {t: folder / f"{prefix}_{t}.csv" for t in ("tracks", "tracksMeta", "recordingMeta")}
    tr, tm, rm = (_csv(paths[t]) for t in ("tracks", "tracksMeta", "recordingMeta"))
    _need(tr, paths["tracks"], ("frame", "id", "x", "y", "width", "height", "xVelocity", "yVelocity"))
    _need(tm, paths["tracksMeta"], ("id", "width", "height", "initialFrame", "finalFrame", "numFrames"))
    _need(rm, paths["recordingMeta"], ("frameRate",))
    fps = float(rm["frameRate"].iloc[0])
    frame = tr["frame"].to_numpy(int) - 1
    vx, vy = tr["xVelocity"].to_numpy(float), -tr["yVelocity"].to_numpy(float)
    n = len(tr)
    col = lambda name, default=np.nan: (  # noqa: E731
        tr[name].to_numpy(float) if name in tr.columns else np.full(n, default)
    )
    tracks = {
        "frame": frame,
        "time": frame / fps,
        "trackId": tr["id"].to_numpy(int),
        "xCenter": tr["x"].to_numpy(float) + tr["width"].to_numpy(float) / 2,
        "yCenter": -(tr["y"].to_numpy(float) + tr["height"].to_numpy(float) / 2),
        "xVelocity": vx,
        "yVelocity": vy,
        "xAcceleration": col("xAcceleration"),
        "yAcceleration": -col("yAcceleration"),
        "speed": np.hypot(vx, vy),
        "heading": wrap_heading(np.degrees(np.arctan2(vy, vx))),
        "laneId": unsentinel(col("laneId", 0), 0),
        "dhw": unsentinel(col("dhw", 0), 0),
        "thw": unsentinel(col("thw", 0), 0),
        "ttc": unsentinel(col("ttc", 0), 0),
    }
    for name in NEIGHBOURS:
        tracks[name] = unsentinel(col(name, 0), 0)
    tracks_df = ordered("tracks", tracks, n)
    speed = tracks_df.groupby("trackId")["speed"]
    ids = tm["id"].astype(int)
    meta_col = lambda name, default=np.nan: (  # noqa: E731
        tm[name] if name in tm.columns else pd.Series(np.full(len(tm), default))
    )
    meta = {
        "trackId": ids.to_numpy(),
        "initialFrame": tm["initialFrame"].to_numpy(int) - 1,
        "finalFrame": tm["finalFrame"].to_numpy(int) - 1,
        "numFrames": tm["numFrames"].to_numpy(int),
        "class": meta_col("class", "unknown").astype(str).str.lower().to_numpy(),
        "length": unsentinel(tm["width"], 0),
        "width": unsentinel(tm["height"], 0),
        "traveledDistance": meta_col("traveledDistance").to_numpy(float),
        "minSpeed": ids.map(speed.min()).to_numpy(float),
        "maxSpeed": ids.map(speed.max()).to_numpy(float),
        "meanSpeed": ids.map(speed.mean()).to_numpy(float),
        "drivingDirection": meta_col("drivingDirection").to_numpy(float),
        "numLaneChanges": meta_col("numLaneChanges").to_numpy(float),
        "minDHW": unsentinel(meta_col("minDHW", -1), -1),
        "minTHW": unsentinel(meta_col("minTHW", -1), -1),
        "minTTC": unsentinel(meta_col("minTTC", -1), -1),
    }
    meta_df = ordered("tracksMeta", meta, len(tm))
    r = rm.iloc[0]
    get = lambda name: r[name] if name in rm.columns and not pd.isna(r[name]) else None  # noqa: E731
    duration = get("duration")
    num_frames = int(round(float(duration) * fps)) if duration is not None else None
    speed_limit = get("speedLimit")
    rec = {
        "recordingId": [info.get("recordingId") or prefix],
        "datasetName": [info.get("datasetName") or "highD"],
        "locationId": [None if get("locationId") is None else str(get("locationId"))],
        "frameRate": [fps],
        "speedLimit": [None if speed_limit is None or float(speed_limit) < 0 else float(speed_limit)],
        "date": [info.get("date")],
        "startTime": [get("startTime")],
        "duration": [duration],
        "numFrames": [num_frames],
        "numTracks": [get("numVehicles")],
        "numCars": [get("numCars")],
        "numTrucks": [get("numTrucks")],
        "totalDrivenDistance": [get("totalDrivenDistance")],
        "totalDrivenTime": [get("totalDrivenTime")],
    }
    rec_df = ordered("recordingMeta", rec, 1)
    return Recording(rec["recordingId"][0], tracks_df, meta_df, rec_df, manifest=None)
