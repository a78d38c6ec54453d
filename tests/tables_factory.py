"""A tiny recording made in code: two lanes, four vehicles, neighbours and headways filled.

Lane 1 (y = +1.75 m) drives towards +x: vehicle 1 ahead of vehicle 2, which
accelerates and drifts slightly to the left. Lane 2 (y = -1.75 m) drives
towards -x: vehicle 3 ahead of the 12 m truck 4, which enters at frame 10.
Ten pixels per metre; some rows are interpolated (no box).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq

from dtdata.building.output import MARKER
from dtdata.validation import schema

FPS = 25.0
FRAMES = 50
SPECS = {
    # id: (first frame, x0, y0, vx, vy, ax, length, width, class, lane)
    1: (0, 40.0, 1.75, 25.0, 0.0, 0.0, 4.5, 1.9, "car", 1),
    2: (0, 10.0, 1.75, 24.0, 0.2, 0.5, 4.2, 1.8, "car", 1),
    3: (0, 80.0, -1.75, -20.0, 0.0, 0.0, 4.8, 2.0, "van", 2),
    4: (10, 120.0, -1.75, -22.0, 0.0, 0.0, 12.0, 2.5, "truck", 2),
}


def _rows() -> pd.DataFrame:
    rows = []
    for tid, (f0, x0, y0, vx, vy, ax, length, width, _cls, lane) in SPECS.items():
        f = np.arange(f0, FRAMES)
        t = (f - f0) / FPS
        x = x0 + vx * t + 0.5 * ax * t**2
        y = y0 + vy * t
        vxt = vx + ax * t
        heading = np.degrees(np.arctan2(vy, vxt))
        interp = (f % 7) == 3
        u, v = 10 * x + 100, -10 * y + 360
        bw = np.where(interp, np.nan, 10 * length)
        bh = np.where(interp, np.nan, 10 * width)
        rows.append(
            pd.DataFrame(
                {
                    "frame": f,
                    "time": f / FPS,
                    "trackId": tid,
                    "xCenter": x,
                    "yCenter": y,
                    "xVelocity": vxt,
                    "yVelocity": vy,
                    "xAcceleration": ax,
                    "yAcceleration": 0.0,
                    "speed": np.hypot(vxt, vy),
                    "heading": heading,
                    "lonVelocity": np.abs(vxt),
                    "latVelocity": vy,
                    "lonAcceleration": np.sign(vx) * ax,
                    "latAcceleration": 0.0,
                    "positionStd": 0.05,
                    "bboxLeft": u - bw / 2 - 3.0,
                    "bboxTop": v - bh / 2 + 2.0,
                    "bboxWidth": bw,
                    "bboxHeight": bh,
                    "uRef": u,
                    "vRef": v,
                    "interpolated": interp,
                    "laneId": lane,
                    "distanceAlong": np.abs(x),
                    "laneOffset": y - y0,
                    "atBorder": False,
                    "registrationDegraded": False,
                    "implausibleMotion": False,
                    "length": length,
                }
            )
        )
    t = pd.concat(rows, ignore_index=True)
    for name in schema.columns("tracks"):
        if name.name not in t:
            t[name.name] = np.nan
    # Neighbours: 2 follows 1 in lane 1; 4 follows 3 in lane 2 (driving -x).
    t = t.set_index(["trackId", "frame"])
    for lead, follow, sign in ((1, 2, 1.0), (3, 4, -1.0)):
        frames = t.loc[follow].index.intersection(t.loc[lead].index)
        a, b = t.loc[lead].loc[frames], t.loc[follow].loc[frames]
        gap = sign * (a.xCenter - b.xCenter) - (a.length + b.length) / 2
        closing = b.lonVelocity - a.lonVelocity
        t.loc[[(follow, f) for f in frames], "precedingId"] = lead
        t.loc[[(lead, f) for f in frames], "followingId"] = follow
        t.loc[[(follow, f) for f in frames], "dhw"] = gap.to_numpy()
        t.loc[[(follow, f) for f in frames], "thw"] = (gap / b.lonVelocity).to_numpy()
        t.loc[[(follow, f) for f in frames], "ttc"] = np.where(closing > 0, gap / closing, np.nan)
    return t.reset_index().sort_values(["trackId", "frame"]).reset_index(drop=True)


def tables() -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame]:
    """The three tables of the recording, as dtdata would write them."""
    t = _rows()
    g = t.groupby("trackId")
    ids = np.array(sorted(SPECS))
    step = g[["xCenter", "yCenter"]].diff()
    dist = np.hypot(step.xCenter, step.yCenter).groupby(t.trackId).sum()
    meta = pd.DataFrame(
        {
            "trackId": ids,
            "initialFrame": g.frame.min().to_numpy(),
            "finalFrame": g.frame.max().to_numpy(),
            "numFrames": g.size().to_numpy(),
            "class": [SPECS[i][8] for i in ids],
            "length": [SPECS[i][6] for i in ids],
            "width": [SPECS[i][7] for i in ids],
            "traveledDistance": dist.to_numpy(),
            "minSpeed": g.speed.min().to_numpy(),
            "maxSpeed": g.speed.max().to_numpy(),
            "meanSpeed": g.speed.mean().to_numpy(),
            "numDetections": (~t.interpolated).groupby(t.trackId).sum().to_numpy(),
            "drivingDirection": [2 if SPECS[i][3] > 0 else 1 for i in ids],
            "stationary": False,
            "numLaneChanges": 0,
            "minDHW": g.dhw.min().to_numpy(),
            "minTHW": g.thw.min().to_numpy(),
            "minTTC": g.ttc.min().to_numpy(),
            "meanPositionStd": 0.05,
            "flagShort": False,
            "flagSpeedOutOfRange": False,
            "flagClassUnstable": False,
            "flagIdSwitch": False,
            "flagOverlap": False,
        }
    )
    rec = pd.DataFrame(
        [
            {
                "recordingId": "rec1",
                "datasetName": "tiny",
                "locationId": "A7",
                "frameRate": FPS,
                "speedLimit": 100 / 3.6,
                "date": "2026-12-14",
                "startTime": "09:30",
                "duration": FRAMES / FPS,
                "numFrames": FRAMES,
                "numTracks": len(ids),
                "numCars": 2,
                "numVans": 1,
                "numTrucks": 1,
                "numBuses": 0,
                "numMotorcycles": 0,
                "numStationaryVehicles": 0,
                "totalDrivenDistance": float(dist.sum()),
                "totalDrivenTime": float(g.size().sum() / FPS),
                "altitude": 50.0,
                "view": "top-down",
                "frameWidth": 1280,
                "frameHeight": 720,
                "numGcps": 6,
                "gcpRmse": 0.001,
                "latOrigin": None,
                "lonOrigin": None,
                "numLanes": 2,
                "medianPositionStd": 0.05,
                "numDegradedFrames": 0,
                "videoStart": 0.0,
                "dtdataVersion": "0.1.0",
            }
        ]
    )
    return t, meta, rec


def make_build(root: Path, recordings: tuple[str, ...] = ("rec1",)) -> Path:
    """Write a build folder with the tiny recording under each name; return the folder."""
    root.mkdir(parents=True, exist_ok=True)
    (root / MARKER).write_text(json.dumps({"dataset": "tiny"}))
    t, m, r = tables()
    for name in recordings:
        folder = root / name
        folder.mkdir()
        r2 = r.assign(recordingId=name)
        for table, df in (("tracks", t), ("tracksMeta", m), ("recordingMeta", r2)):
            pq.write_table(schema.to_arrow(table, df), folder / f"{table}.parquet")
        manifest = {
            "recordingId": name,
            "schemaVersions": {x: schema.schema_version(x) for x in schema.TABLES},
            "calibration": {"homography": [[0.1, 0, -10.0], [0, -0.1, 36.0], [0, 0, 1]]},
        }
        (folder / "manifest.json").write_text(json.dumps(manifest))
    return root
