"""NGSIM vehicle trajectories: one CSV per recording, feet, 10 Hz.

The columns are those of the public NGSIM trajectory files (US-101, I-80),
spelt as data.transportation.gov spells them, ``v_length`` included:
``Vehicle_ID, Frame_ID, Total_Frames, Global_Time, Local_X, Local_Y,
Global_X, Global_Y, v_length, v_Width, v_Class, v_Vel, v_Acc, Lane_ID,
Preceding, Following, Space_Headway, Time_Headway``.

Conversion rules (see ``docs/exports.md``):

- Tracks are resampled to 10 Hz (:func:`resample`): rows at every multiple
  of 0.1 s inside the track, interpolated linearly in time (heading
  unwrapped); ids and lanes come from the nearest original frame.
- ``Frame_ID = round(time * 10) + 1``; ``Global_Time`` is milliseconds since
  the Unix epoch at the recording's date and start time (taken as UTC), or
  from the recording start when those are unknown.
- The reference point is the front centre: centre + length / 2 along the
  heading. ``Global_X``/``Global_Y`` are that point in dtdata's ground frame,
  in feet; ``Local_Y = Global_X`` (along the road) and ``Local_X = -Global_Y``
  (to the right of a vehicle driving towards +x).
- ``v_Vel`` is the speed (ft/s), ``v_Acc`` the acceleration along the heading
  (ft/s²), ``v_Class`` 1 motorcycle, 2 car or van, 3 truck or bus (0 other).
- ``Space_Headway`` is front to front (dtdata's bumper gap ``dhw`` plus the
  preceding vehicle's length, ft); ``Time_Headway = Space_Headway / v_Vel``.
  0 marks "no such vehicle" in ``Preceding``, ``Following``, ``Lane_ID``,
  ``Space_Headway`` and ``Time_Headway``; 9999.99 is a stopped vehicle's
  ``Time_Headway``.

Example:
    >>> from dtdata.formats._common import export_build
    >>> export_build("build/demo", "ngsim", "exports/ngsim")  # doctest: +SKIP
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pandas as pd

from dtdata.errors import InputError
from dtdata.formats._common import (
    EXPORT_MARKER,
    FEET,
    Exporter,
    Recording,
    nullable_ids,
    num_stationary,
    ordered,
    read_export,
    wrap_heading,
    write_csv,
)

__all__ = ["NgsimExporter", "COLUMNS", "resample", "HZ", "match_columns"]

COLUMNS = (
    "Vehicle_ID", "Frame_ID", "Total_Frames", "Global_Time", "Local_X", "Local_Y", "Global_X",
    "Global_Y", "v_length", "v_Width", "v_Class", "v_Vel", "v_Acc", "Lane_ID", "Preceding",
    "Following", "Space_Headway", "Time_Headway",
)  # fmt: skip
#: Optional columns of the 25-column public files; read if present, never written.
OPTIONAL = ("O_Zone", "D_Zone", "Int_ID", "Section_ID", "Direction", "Movement", "Location")
HZ = 10.0
STOPPED_HEADWAY = 9999.99
CLASSES = {"motorcycle": 1, "car": 2, "van": 2, "truck": 3, "bus": 3}
_BACK = {1: "motorcycle", 2: "car", 3: "truck"}
_NUMERIC = ("xCenter", "yCenter", "xVelocity", "yVelocity", "xAcceleration", "yAcceleration", "speed")
_NEAREST = ("laneId", "precedingId", "followingId", "dhw", "interpolated")
_HEADING_MIN_SPEED = 0.5  # m/s; below it the heading is held


def resample(tracks: pd.DataFrame, hz: float = HZ) -> pd.DataFrame:
    """Resample a dtdata tracks table to ``hz`` rows per second.

    Each track gets a row at every multiple of ``1 / hz`` s between its first
    and last time; numbers are interpolated linearly, heading after
    unwrapping, and ids, lanes, ``dhw`` and flags are taken from the nearest
    original row.

    Returns:
        Columns ``time``, ``trackId``, ``heading`` and those in ``_NUMERIC``
        and ``_NEAREST`` that the input has.

    Example:
        >>> t = pd.DataFrame({"trackId": 1, "time": [0, 1/30, 2/30, 3/30], "xCenter": [0, 1, 2, 3.0],
        ...                   "heading": 0.0})
        >>> resample(t).xCenter.round(6).tolist()
        [0.0, 3.0]
    """
    parts = []
    for tid, g in tracks.sort_values(["trackId", "time"]).groupby("trackId", sort=True):
        t = g["time"].to_numpy(float)
        k = np.arange(np.ceil(t[0] * hz - 1e-6), np.floor(t[-1] * hz + 1e-6) + 1)
        if k.size == 0:
            continue
        tk = k / hz
        out: dict[str, np.ndarray] = {"time": tk, "trackId": np.full(k.size, tid)}
        for name in _NUMERIC:
            if name in g:
                out[name] = np.interp(tk, t, g[name].to_numpy(float))
        if "heading" in g:
            h = np.degrees(np.unwrap(np.radians(g["heading"].to_numpy(float))))
            hk = np.interp(tk, t, h)
            out["heading"] = wrap_heading(hk)
        hi = np.clip(np.searchsorted(t, tk), 0, len(t) - 1)
        lo = np.clip(hi - 1, 0, len(t) - 1)
        near = np.where(np.abs(t[lo] - tk) <= np.abs(t[hi] - tk), lo, hi)
        for name in _NEAREST:
            if name in g:
                out[name] = g[name].to_numpy()[near]
        parts.append(pd.DataFrame(out))
    if not parts:
        return pd.DataFrame(columns=["time", "trackId"])
    return pd.concat(parts, ignore_index=True)


def _start_ms(rec: Recording) -> int:
    r = rec.recordingMeta.iloc[0]
    day, clock = r.get("date"), r.get("startTime")
    if not isinstance(day, str):
        return 0
    clock = clock if isinstance(clock, str) else "00:00"
    try:
        start = datetime.fromisoformat(f"{day}T{clock}").replace(tzinfo=UTC)
    except ValueError:
        return 0
    return int(round(start.timestamp() * 1000))


def _table(rec: Recording) -> pd.DataFrame:
    meta = rec.tracksMeta.set_index("trackId")
    length = pd.to_numeric(meta["length"], errors="coerce")
    width = pd.to_numeric(meta["width"], errors="coerce")
    rs = resample(rec.tracks)
    if rs.empty:
        return pd.DataFrame(columns=list(COLUMNS))
    tid = rs["trackId"].to_numpy(int)
    L = pd.Series(tid).map(length).to_numpy(float)
    W = pd.Series(tid).map(width).to_numpy(float)
    h = np.radians(rs["heading"].to_numpy(float))
    c, s = np.cos(h), np.sin(h)
    half = np.nan_to_num(L, nan=0.0) / 2
    fx, fy = rs["xCenter"].to_numpy() + half * c, rs["yCenter"].to_numpy() + half * s
    speed = rs["speed"].to_numpy()
    acc = rs["xAcceleration"].to_numpy() * c + rs["yAcceleration"].to_numpy() * s
    frame_id = np.round(rs["time"].to_numpy() * HZ).astype(np.int64) + 1
    present = pd.MultiIndex.from_arrays([tid, frame_id])

    def here(ids: np.ndarray) -> np.ndarray:
        """Neighbour ids with those absent from the 10 Hz rows of that instant set to NaN."""
        ok = np.isfinite(ids)
        keys = pd.MultiIndex.from_arrays([np.where(ok, ids, -1).astype(np.int64), frame_id])
        return np.where(ok & keys.isin(present), ids, np.nan)

    pre = here(nullable_ids(rs["precedingId"]))
    following = here(nullable_ids(rs["followingId"]))
    pre_len = pd.Series(pre).map(length).to_numpy(float)
    dhw = nullable_ids(rs["dhw"])
    spacing = np.where(np.isnan(pre) | np.isnan(dhw), 0.0, (dhw + np.nan_to_num(pre_len)) / FEET)
    with np.errstate(divide="ignore", invalid="ignore"):
        headway = np.where(speed > 0, spacing * FEET / speed, STOPPED_HEADWAY)
    headway = np.where(spacing == 0, 0.0, headway)
    classes = pd.Series(tid).map(meta["class"]).map(CLASSES).fillna(0).astype(int).to_numpy()
    df = pd.DataFrame(
        {
            "Vehicle_ID": tid,
            "Frame_ID": frame_id,
            "Total_Frames": pd.Series(tid).map(pd.Series(tid).value_counts()).to_numpy(),
            "Global_Time": _start_ms(rec) + np.round(rs["time"].to_numpy() * 1000).astype(np.int64),
            "Local_X": -fy / FEET,
            "Local_Y": fx / FEET,
            "Global_X": fx / FEET,
            "Global_Y": fy / FEET,
            "v_length": np.nan_to_num(L, nan=0.0) / FEET,
            "v_Width": np.nan_to_num(W, nan=0.0) / FEET,
            "v_Class": classes,
            "v_Vel": speed / FEET,
            "v_Acc": acc / FEET,
            "Lane_ID": np.nan_to_num(nullable_ids(rs["laneId"]), nan=0).astype(int),
            "Preceding": np.nan_to_num(pre, nan=0).astype(int),
            "Following": np.nan_to_num(following, nan=0).astype(int),
            "Space_Headway": spacing,
            "Time_Headway": headway,
        },
        columns=list(COLUMNS),
    )
    return df.sort_values(["Vehicle_ID", "Frame_ID"], kind="stable").reset_index(drop=True)


def match_columns(names: Sequence[str]) -> tuple[dict[str, str], list[str]]:
    """Map file column names to :data:`COLUMNS` / :data:`OPTIONAL`, ignoring case.

    Returns:
        (``{file name: canonical name}``, file names whose case differs).

    Example:
        >>> match_columns(["vehicle_id", "v_Length"])
        ({'vehicle_id': 'Vehicle_ID', 'v_Length': 'v_length'}, ['vehicle_id', 'v_Length'])
    """
    known = {c.lower(): c for c in (*COLUMNS, *OPTIONAL)}
    mapping, odd = {}, []
    for name in names:
        canon = known.get(str(name).strip().lower())
        if canon is not None:
            mapping[name] = canon
            if name != canon:
                odd.append(name)
    return mapping, odd


class NgsimExporter(Exporter):
    """NGSIM: ``NN_trajectories.csv`` per recording, feet, 10 Hz, front-centre reference point."""

    name = "ngsim"
    summary = "NGSIM trajectories: feet, ft/s, front centre, 10 Hz, Global_Time in ms"

    def write(self, recordings: Sequence[Recording], folder: Path) -> list[Path]:
        """Write one ``NN_trajectories.csv`` per recording."""
        written, index = [], []
        for number, rec in enumerate(recordings, start=1):
            prefix = f"{number:02d}"
            path = folder / f"{prefix}_trajectories.csv"
            write_csv(_table(rec), path, "%.3f")
            written.append(path)
            r = rec.recordingMeta.iloc[0]
            index.append(
                {
                    "prefix": prefix,
                    "recordingId": rec.recording_id,
                    "datasetName": r.get("datasetName"),
                    "sourceFrameRate": float(r["frameRate"]),
                    "startMs": _start_ms(rec),
                    "numStationaryVehicles": num_stationary(rec),
                }
            )
        (folder / EXPORT_MARKER).write_text(json.dumps({"recordings": index}, indent=2) + "\n", encoding="utf-8")
        return written

    def read(self, folder: str | Path) -> list[Recording]:
        """Read ``*_trajectories.csv`` (or any ``*.csv``) NGSIM files into dtdata tables at 10 Hz.

        The recordings come back at 10 Hz: ``frame = Frame_ID - 1``,
        ``frameRate`` 10; recording ids come from ``export.json`` when present.
        """
        folder = Path(folder)
        files = sorted(folder.glob("*_trajectories.csv")) or sorted(folder.glob("*.csv"))
        if not files:
            raise InputError(f"{folder}: no *.csv files; expected NGSIM trajectory files")
        index = {e["prefix"]: e for e in read_export(folder).get("recordings", [])}
        return [read_file(f, index.get(f.name.split("_")[0], {})) for f in files]


def read_file(path: Path, info: dict | None = None) -> Recording:
    """Read one NGSIM trajectory CSV into dtdata tables (column names matched ignoring case).

    Raises:
        InputError: The file is unreadable or lacks a needed column.
    """
    info = info or {}
    try:
        raw = pd.read_csv(path)
    except (ValueError, OSError) as exc:
        raise InputError(f"{path}: cannot read as CSV: {exc}") from None
    mapping, _ = match_columns(list(raw.columns))
    raw = raw.rename(columns=mapping)
    need = ("Vehicle_ID", "Frame_ID", "Global_X", "Global_Y", "v_length", "v_Vel")
    missing = [c for c in need if c not in raw.columns]
    if missing:
        raise InputError(f"{path}: missing column(s) {', '.join(missing)}; run dtdata validate --format ngsim")
    raw = raw.sort_values(["Vehicle_ID", "Frame_ID"], kind="stable").reset_index(drop=True)
    fps = HZ
    time = (raw["Frame_ID"].to_numpy(float) - 1) / HZ
    fx, fy = raw["Global_X"].to_numpy(float) * FEET, raw["Global_Y"].to_numpy(float) * FEET
    L = raw["v_length"].to_numpy(float) * FEET
    speed = raw["v_Vel"].to_numpy(float) * FEET
    heading = np.zeros(len(raw))
    for _, idx in raw.groupby("Vehicle_ID").indices.items():
        heading[idx] = _centre_heading(fx[idx], fy[idx], time[idx], L[idx])
    c, s = np.cos(heading), np.sin(heading)
    acc = raw["v_Acc"].to_numpy(float) * FEET if "v_Acc" in raw else np.full(len(raw), np.nan)
    opt = lambda name: raw[name].to_numpy(float) if name in raw else np.zeros(len(raw))  # noqa: E731
    pre = opt("Preceding")
    frames = np.round(time * fps).astype(int)
    tracks = {
        "frame": frames,
        "time": frames / fps,
        "trackId": raw["Vehicle_ID"].to_numpy(int),
        "xCenter": fx - L / 2 * c,
        "yCenter": fy - L / 2 * s,
        "xVelocity": speed * c,
        "yVelocity": speed * s,
        "xAcceleration": acc * c,
        "yAcceleration": acc * s,
        "speed": speed,
        "heading": wrap_heading(np.degrees(heading)),
        "laneId": np.where(opt("Lane_ID") > 0, opt("Lane_ID"), np.nan),
        "precedingId": np.where(pre > 0, pre, np.nan),
        "followingId": np.where(opt("Following") > 0, opt("Following"), np.nan),
    }
    lengths = pd.Series(L, index=raw["Vehicle_ID"]).groupby(level=0).first()
    spacing = opt("Space_Headway") * FEET
    pre_len = pd.Series(pre).map(lengths).to_numpy(float)
    tracks["dhw"] = np.where((pre > 0) & (spacing > 0), spacing - pre_len, np.nan)
    tracks_df = ordered("tracks", tracks, len(raw))
    g = tracks_df.groupby("trackId")
    ids = np.array(sorted(g.groups), dtype=int)
    first = raw.groupby("Vehicle_ID").first().reindex(ids)
    width = first["v_Width"].to_numpy(float) * FEET if "v_Width" in first else np.full(ids.size, np.nan)
    cls = first["v_Class"].map(_BACK).fillna("unknown") if "v_Class" in first else pd.Series(["unknown"] * ids.size)
    meta = {
        "trackId": ids,
        "initialFrame": g["frame"].min().reindex(ids).to_numpy(),
        "finalFrame": g["frame"].max().reindex(ids).to_numpy(),
        "numFrames": g.size().reindex(ids).to_numpy(),
        "class": cls.to_numpy(),
        "length": np.where(first["v_length"].to_numpy(float) > 0, first["v_length"].to_numpy(float) * FEET, np.nan),
        "width": np.where(width > 0, width, np.nan),
        "minSpeed": g["speed"].min().reindex(ids).to_numpy(),
        "maxSpeed": g["speed"].max().reindex(ids).to_numpy(),
        "meanSpeed": g["speed"].mean().reindex(ids).to_numpy(),
    }
    meta_df = ordered("tracksMeta", meta, ids.size)
    num_frames = int(frames.max()) + 1 if frames.size else 0
    rid = info.get("recordingId") or path.stem
    rec = {
        "recordingId": [rid],
        "datasetName": [info.get("datasetName") or "NGSIM"],
        "frameRate": [fps],
        "numFrames": [num_frames],
        "duration": [num_frames / fps],
        "numTracks": [ids.size],
    }
    return Recording(rid, tracks_df, meta_df, ordered("recordingMeta", rec, 1))



def _centre_heading(fx: np.ndarray, fy: np.ndarray, t: np.ndarray, length: np.ndarray) -> np.ndarray:
    """Heading (radians) of the centre's path, the centre being ``length / 2`` behind the front point.

    The heading places the centre, and the centre's path gives the heading:
    start from the front point's path and refine three times.
    """
    h = _path_heading(fx, fy, t)
    half = np.nan_to_num(length) / 2
    for _ in range(3):
        h = _path_heading(fx - half * np.cos(h), fy - half * np.sin(h), t, fallback=h)
    return h


def _path_heading(
    x: np.ndarray, y: np.ndarray, t: np.ndarray, fallback: np.ndarray | None = None
) -> np.ndarray:
    """Heading (radians) of a path from its finite differences, held where it barely moves."""
    n = x.size
    if n < 2:
        return np.zeros(n) if fallback is None else fallback
    dx, dy = np.gradient(x, t), np.gradient(y, t)
    moving = np.hypot(dx, dy) >= _HEADING_MIN_SPEED
    h = np.arctan2(dy, dx)
    if not moving.any():
        return np.zeros(n) if fallback is None else fallback
    idx = np.where(moving, np.arange(n), -1)
    idx = np.maximum.accumulate(idx)
    first = int(np.flatnonzero(moving)[0])
    idx = np.where(idx < 0, first, idx)
    return h[idx]
