"""The inD layout: ``NN_tracks.csv``, ``NN_tracksMeta.csv``, ``NN_recordingMeta.csv``.

inD counts frames and track ids from 0 (``trackId - 1``), uses the same
right-handed metric frame as dtdata (y up, footprint centre), heading in
degrees in [0, 360), and longitudinal/lateral components relative to the
vehicle's heading (not to the lane, as dtdata's are). Classes are inD's:
``car``, ``van``, ``truck_bus``, ``motorcycle``, ``bicycle``,
``pedestrian``. A missing number is an empty cell; ``speedLimit`` is -1
when unknown. ``NN_background.png`` is the site's picture when one is at
hand (as highD's ``NN_highway.png``).

Example:
    >>> from dtdata.formats._common import export_build
    >>> export_build("build/demo", "ind", "exports/ind")  # doctest: +SKIP
"""

from __future__ import annotations

import json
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
    num_stationary,
    ordered,
    read_export,
    reference_image,
    write_csv,
)

__all__ = ["IndExporter", "TRACKS_COLUMNS", "TRACKS_META_COLUMNS", "RECORDING_META_COLUMNS", "CLASSES"]

TRACKS_COLUMNS = (
    "recordingId", "trackId", "frame", "trackLifetime", "xCenter", "yCenter", "heading", "width",
    "length", "xVelocity", "yVelocity", "xAcceleration", "yAcceleration", "lonVelocity",
    "latVelocity", "lonAcceleration", "latAcceleration",
)  # fmt: skip
TRACKS_META_COLUMNS = (
    "recordingId", "trackId", "initialFrame", "finalFrame", "numFrames", "width", "length", "class",
)  # fmt: skip
RECORDING_META_COLUMNS = (
    "recordingId", "locationId", "frameRate", "speedLimit", "weekday", "startTime", "duration",
    "numTracks", "numVehicles", "numVRUs", "latLocation", "lonLocation", "xUtmOrigin", "yUtmOrigin",
    "orthoPxToMeter",
)  # fmt: skip
#: dtdata class -> inD class.
CLASSES = {
    "car": "car", "van": "van", "truck": "truck_bus", "bus": "truck_bus", "motorcycle": "motorcycle",
    "bicycle": "bicycle", "person": "pedestrian", "unknown": "unknown",
}  # fmt: skip
_BACK = {"car": "car", "van": "van", "truck_bus": "truck", "truck": "truck", "bus": "bus",
         "motorcycle": "motorcycle", "bicycle": "bicycle", "pedestrian": "person"}  # fmt: skip
_VRU = ("bicycle", "person")
_WEEKDAYS = ("Monday", "Tuesday", "Wednesday", "Thursday", "Friday", "Saturday", "Sunday")
DECIMALS = 5
_FLOAT = f"%.{DECIMALS}f"


def _metres_per_pixel(rec: Recording) -> float:
    """Metres per reference pixel at the frame centre, from the manifest's homography (NaN if none)."""
    try:
        H = np.asarray((rec.manifest or {})["calibration"]["homography"], dtype=float)
        r = rec.recordingMeta.iloc[0]
        u, v = float(r["frameWidth"]) / 2, float(r["frameHeight"]) / 2
    except (KeyError, TypeError, ValueError):
        return float("nan")
    pts = np.array([[u, v, 1.0], [u + 1, v, 1.0], [u, v + 1, 1.0]]) @ H.T
    g = pts[:, :2] / pts[:, 2:]
    return float(np.sqrt(abs(np.linalg.det(np.stack([g[1] - g[0], g[2] - g[0]])))))


def _utm(lat: float, lon: float) -> tuple[float, float]:
    if not (np.isfinite(lat) and np.isfinite(lon)):
        return 0.0, 0.0
    from pyproj import CRS, Transformer

    zone = int((lon + 180) // 6) + 1
    crs = CRS.from_dict({"proj": "utm", "zone": zone, "south": lat < 0})
    x, y = Transformer.from_crs("EPSG:4326", crs, always_xy=True).transform(lon, lat)
    return float(x), float(y)


def _num(value: object) -> float:
    try:
        out = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return float("nan")
    return out


class IndExporter(Exporter):
    """inD: the same three tables as highD, in inD's columns and conventions."""

    name = "ind"
    summary = "inD layout: 0-based frames and ids, centre, y up, heading in [0, 360)"

    def write(self, recordings: Sequence[Recording], folder: Path) -> list[Path]:
        """Write ``NN_tracks.csv``, ``NN_tracksMeta.csv`` and ``NN_recordingMeta.csv`` per recording."""
        written, index = [], []
        for number, rec in enumerate(recordings, start=1):
            prefix = f"{number:02d}"
            for table, df in (
                ("tracks", self._tracks(rec, number)),
                ("tracksMeta", self._meta(rec, number)),
                ("recordingMeta", self._recording(rec, number)),
            ):
                path = folder / f"{prefix}_{table}.csv"
                write_csv(df, path, _FLOAT)
                written.append(path)
            image = reference_image(rec)
            if image is not None:
                target = folder / f"{prefix}_background.png"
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
                    "startTime": r.get("startTime") if isinstance(r.get("startTime"), str) else None,
                    "numStationaryVehicles": num_stationary(rec),
                }
            )
        (folder / EXPORT_MARKER).write_text(json.dumps({"recordings": index}, indent=2) + "\n", encoding="utf-8")
        return written

    @staticmethod
    def _tracks(rec: Recording, number: int) -> pd.DataFrame:
        t = rec.tracks.sort_values(["trackId", "frame"], kind="stable").reset_index(drop=True)
        meta = rec.tracksMeta.set_index("trackId")
        first = t["trackId"].map(meta["initialFrame"]).to_numpy(int)
        h = np.radians(t["heading"].to_numpy(float))
        c, s = np.cos(h), np.sin(h)
        vx, vy = t["xVelocity"].to_numpy(float), t["yVelocity"].to_numpy(float)
        ax, ay = t["xAcceleration"].to_numpy(float), t["yAcceleration"].to_numpy(float)
        return pd.DataFrame(
            {
                "recordingId": number,
                "trackId": t["trackId"].to_numpy(int) - 1,
                "frame": t["frame"].to_numpy(int),
                "trackLifetime": t["frame"].to_numpy(int) - first,
                "xCenter": t["xCenter"].to_numpy(float),
                "yCenter": t["yCenter"].to_numpy(float),
                "heading": np.mod(t["heading"].to_numpy(float), 360.0),
                "width": t["trackId"].map(meta["width"]).to_numpy(float),
                "length": t["trackId"].map(meta["length"]).to_numpy(float),
                "xVelocity": vx,
                "yVelocity": vy,
                "xAcceleration": ax,
                "yAcceleration": ay,
                "lonVelocity": vx * c + vy * s,
                "latVelocity": -vx * s + vy * c,
                "lonAcceleration": ax * c + ay * s,
                "latAcceleration": -ax * s + ay * c,
            },
            columns=list(TRACKS_COLUMNS),
        )

    @staticmethod
    def _meta(rec: Recording, number: int) -> pd.DataFrame:
        m = rec.tracksMeta.sort_values("trackId").reset_index(drop=True)
        return pd.DataFrame(
            {
                "recordingId": number,
                "trackId": m["trackId"].to_numpy(int) - 1,
                "initialFrame": m["initialFrame"].to_numpy(int),
                "finalFrame": m["finalFrame"].to_numpy(int),
                "numFrames": m["numFrames"].to_numpy(int),
                "width": m["width"].to_numpy(float),
                "length": m["length"].to_numpy(float),
                "class": m["class"].map(CLASSES).fillna("unknown").to_numpy(),
            },
            columns=list(TRACKS_META_COLUMNS),
        )

    @staticmethod
    def _recording(rec: Recording, number: int) -> pd.DataFrame:
        r = rec.recordingMeta.iloc[0]
        day = r.get("date")
        weekday = _WEEKDAYS[Date.fromisoformat(day).weekday()] if isinstance(day, str) else ""
        start = r.get("startTime")
        hour = int(start[:2]) if isinstance(start, str) and start[:2].isdigit() else -1
        vru = rec.tracksMeta["class"].isin(_VRU)
        lat, lon = _num(r.get("latOrigin")), _num(r.get("lonOrigin"))
        xu, yu = _utm(lat, lon)
        limit = _num(r.get("speedLimit"))
        return pd.DataFrame(
            [
                {
                    "recordingId": number,
                    "locationId": r.get("locationId") if isinstance(r.get("locationId"), str) else "",
                    "frameRate": float(r["frameRate"]),
                    "speedLimit": limit if np.isfinite(limit) else -1.0,
                    "weekday": weekday,
                    "startTime": hour,
                    "duration": float(r["duration"]),
                    "numTracks": len(rec.tracksMeta),
                    "numVehicles": int((~vru).sum()),
                    "numVRUs": int(vru.sum()),
                    "latLocation": lat if np.isfinite(lat) else 0.0,
                    "lonLocation": lon if np.isfinite(lon) else 0.0,
                    "xUtmOrigin": xu,
                    "yUtmOrigin": yu,
                    "orthoPxToMeter": _metres_per_pixel(rec),
                }
            ],
            columns=list(RECORDING_META_COLUMNS),
        )

    def read(self, folder: str | Path) -> list[Recording]:
        """Read ``NN_*.csv`` inD files back into dtdata tables (1-based track ids)."""
        folder = Path(folder)
        prefixes = sorted(p.name[: -len("_tracks.csv")] for p in folder.glob("*_tracks.csv"))
        if not prefixes:
            raise InputError(f"{folder}: no *_tracks.csv files; expected an inD data folder")
        index = {e["prefix"]: e for e in read_export(folder).get("recordings", [])}
        return [_read_one(folder, p, index.get(p, {})) for p in prefixes]


def _csv(path: Path, need: Sequence[str]) -> pd.DataFrame:
    if not path.is_file():
        raise InputError(f"{path}: file not found; expected it next to the other inD files")
    try:
        df = pd.read_csv(path, keep_default_na=False, na_values=[""])
    except (ValueError, OSError) as exc:
        raise InputError(f"{path}: cannot read as CSV: {exc}") from None
    missing = [n for n in need if n not in df.columns]
    if missing:
        raise InputError(f"{path}: missing column(s) {', '.join(missing)}; run dtdata validate --format ind")
    return df


def _read_one(folder: Path, prefix: str, info: dict) -> Recording:
    tr = _csv(folder / f"{prefix}_tracks.csv", TRACKS_COLUMNS[1:13])
    tm = _csv(folder / f"{prefix}_tracksMeta.csv", TRACKS_META_COLUMNS[1:])
    rm = _csv(folder / f"{prefix}_recordingMeta.csv", ("frameRate", "duration"))
    fps = float(rm["frameRate"].iloc[0])
    vx, vy = tr["xVelocity"].to_numpy(float), tr["yVelocity"].to_numpy(float)
    heading = tr["heading"].to_numpy(float)
    tracks = {
        "frame": tr["frame"].to_numpy(int),
        "time": tr["frame"].to_numpy(int) / fps,
        "trackId": tr["trackId"].to_numpy(int) + 1,
        "xCenter": tr["xCenter"].to_numpy(float),
        "yCenter": tr["yCenter"].to_numpy(float),
        "xVelocity": vx,
        "yVelocity": vy,
        "xAcceleration": tr["xAcceleration"].to_numpy(float),
        "yAcceleration": tr["yAcceleration"].to_numpy(float),
        "speed": np.hypot(vx, vy),
        "heading": np.where(heading > 180.0, heading - 360.0, heading),
    }
    tracks_df = ordered("tracks", tracks, len(tr))
    speed = tracks_df.groupby("trackId")["speed"]
    ids = tm["trackId"].astype(int) + 1
    meta = {
        "trackId": ids.to_numpy(),
        "initialFrame": tm["initialFrame"].to_numpy(int),
        "finalFrame": tm["finalFrame"].to_numpy(int),
        "numFrames": tm["numFrames"].to_numpy(int),
        "class": tm["class"].astype(str).map(_BACK).fillna("unknown").to_numpy(),
        "length": tm["length"].to_numpy(float),
        "width": tm["width"].to_numpy(float),
        "minSpeed": ids.map(speed.min()).to_numpy(float),
        "maxSpeed": ids.map(speed.max()).to_numpy(float),
        "meanSpeed": ids.map(speed.mean()).to_numpy(float),
    }
    meta_df = ordered("tracksMeta", meta, len(tm))
    r = rm.iloc[0]
    get = lambda name: r[name] if name in rm.columns and not pd.isna(r[name]) else None  # noqa: E731
    limit = get("speedLimit")
    lat, lon = get("latLocation"), get("lonLocation")
    geo = lat is not None and lon is not None and (float(lat), float(lon)) != (0.0, 0.0)
    rec = {
        "recordingId": [info.get("recordingId") or prefix],
        "datasetName": [info.get("datasetName") or "inD"],
        "locationId": [None if get("locationId") is None else str(get("locationId"))],
        "frameRate": [fps],
        "speedLimit": [None if limit is None or float(limit) < 0 else float(limit)],
        "date": [info.get("date")],
        "startTime": [info.get("startTime")],
        "duration": [float(r["duration"])],
        "numFrames": [int(round(float(r["duration"]) * fps))],
        "numTracks": [get("numTracks")],
        "latOrigin": [float(lat) if geo else None],
        "lonOrigin": [float(lon) if geo else None],
    }
    return Recording(rec["recordingId"][0], tracks_df, meta_df, ordered("recordingMeta", rec, 1))
