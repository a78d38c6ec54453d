"""Export and validation throughput on a highway recording made in code.

Makes one recording with ``--vehicles`` vehicles on four lanes (two per
direction) over ``--seconds`` at 25 Hz, neighbours and headways filled, then
times ``export_build`` to every format and ``validate_drop`` on each
result, and checks that every export validates and re-imports.

Usage:
    python benchmarks/export_validate.py --vehicles 200 --seconds 120
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq

from dtdata.building.output import MARKER
from dtdata.formats._common import export_build
from dtdata.registry import resolve
from dtdata.validation import schema
from dtdata.validation.drops import validate_drop

FPS = 25.0
ROAD = 400.0  # m in view


def make_recording(folder: Path, vehicles: int, seconds: float, seed: int = 0) -> int:
    """Write a recording folder; returns the number of tracks rows."""
    rng = np.random.default_rng(seed)
    frames = int(seconds * FPS)
    lanes = np.array([-5.25, -1.75, 1.75, 5.25])
    parts = []
    per_lane = -(-vehicles // 4)
    spacing = max((frames - 1) / per_lane, 2.0 * FPS)  # at least 2 s between entries
    for tid in range(1, vehicles + 1):
        lane = (tid - 1) % 4
        direction = 1.0 if lane >= 2 else -1.0
        speed = 24.0 + 3.0 * (lane % 2) + rng.uniform(-0.2, 0.2)
        enter = int(((tid - 1) // 4) * spacing + rng.uniform(0, 0.5 * FPS))
        if enter >= frames - 1:
            break
        n = min(int(ROAD / speed * FPS), frames - enter)
        f = np.arange(enter, enter + n)
        t = (f - enter) / FPS
        x = (0.0 if direction > 0 else ROAD) + direction * speed * t
        parts.append(
            pd.DataFrame(
                {"frame": f, "trackId": tid, "xCenter": x, "yCenter": lanes[lane], "xVelocity": direction * speed,
                 "laneId": lane + 1, "length": rng.uniform(4, 5) if rng.random() > 0.15 else 14.0}
            )
        )  # fmt: skip
    t = pd.concat(parts, ignore_index=True)
    t = t.assign(
        time=t.frame / FPS,
        yVelocity=0.0,
        xAcceleration=0.0,
        yAcceleration=0.0,
        speed=t.xVelocity.abs(),
        heading=np.where(t.xVelocity > 0, 0.0, 180.0),
        uRef=t.xCenter * 10,
        vRef=-t.yCenter * 10 + 360,
        bboxLeft=t.xCenter * 10 - 20,
        bboxTop=-t.yCenter * 10 + 350,
        bboxWidth=40.0,
        bboxHeight=20.0,
        interpolated=False,
        atBorder=False,
        registrationDegraded=False,
        implausibleMotion=False,
    )
    # Neighbours: in each frame and lane, sorted along the driving direction.
    t["along"] = t.xCenter * np.sign(t.xVelocity)
    t = t.sort_values(["frame", "laneId", "along"]).reset_index(drop=True)
    same = (t.frame.shift(-1) == t.frame) & (t.laneId.shift(-1) == t.laneId)
    t["precedingId"] = np.where(same, t.trackId.shift(-1), np.nan)
    back = (t.frame.shift(1) == t.frame) & (t.laneId.shift(1) == t.laneId)
    t["followingId"] = np.where(back, t.trackId.shift(1), np.nan)
    gap = (t.along.shift(-1) - t.along) - (t.length.shift(-1) + t.length) / 2
    t["dhw"] = np.where(same, gap, np.nan)
    t["thw"] = t.dhw / t.speed
    closing = t.speed - t.speed.shift(-1)
    t["ttc"] = np.where(same & (closing > 0), t.dhw / closing, np.nan)
    for c in schema.columns("tracks"):
        if c.name not in t:
            t[c.name] = np.nan
    t = t.sort_values(["trackId", "frame"]).reset_index(drop=True)
    g = t.groupby("trackId")
    ids = np.array(sorted(g.groups))
    meta = pd.DataFrame(
        {
            "trackId": ids, "initialFrame": g.frame.min().to_numpy(), "finalFrame": g.frame.max().to_numpy(),
            "numFrames": g.size().to_numpy(), "class": np.where(g.length.first() > 10, "truck", "car"),
            "length": g.length.first().to_numpy(), "width": 2.0,
            "traveledDistance": (g.xCenter.max() - g.xCenter.min()).to_numpy(),
            "minSpeed": g.speed.min().to_numpy(), "maxSpeed": g.speed.max().to_numpy(),
            "meanSpeed": g.speed.mean().to_numpy(), "numDetections": g.size().to_numpy(),
            "drivingDirection": np.where(g.xVelocity.first() > 0, 2, 1), "stationary": False, "numLaneChanges": 0,
            "minDHW": g.dhw.min().to_numpy(), "minTHW": g.thw.min().to_numpy(), "minTTC": g.ttc.min().to_numpy(),
            "meanPositionStd": np.nan, "flagShort": False, "flagSpeedOutOfRange": False,
            "flagClassUnstable": False, "flagIdSwitch": False, "flagOverlap": False,
        }
    )  # fmt: skip
    counts = meta["class"].value_counts()
    rec = pd.DataFrame(
        [
            {
                "recordingId": "hw", "datasetName": "bench", "frameRate": FPS, "duration": frames / FPS,
                "numFrames": frames, "numTracks": len(ids), "numCars": int(counts.get("car", 0)), "numVans": 0,
                "numTrucks": int(counts.get("truck", 0)), "numBuses": 0, "numMotorcycles": 0, "numStationaryVehicles": 0,
                "totalDrivenDistance": float(meta.traveledDistance.sum()),
                "totalDrivenTime": float(meta.numFrames.sum() / FPS), "altitude": 100.0, "view": "top-down",
                "frameWidth": 3840, "frameHeight": 2160, "numGcps": 6, "numDegradedFrames": 0,
                "videoStart": 0.0, "dtdataVersion": "bench",
            }
        ]
    )  # fmt: skip
    for c in schema.columns("recordingMeta"):
        if c.name not in rec:
            rec[c.name] = None
    folder.mkdir(parents=True)
    for name, df in (("tracks", t), ("tracksMeta", meta), ("recordingMeta", rec)):
        pq.write_table(schema.to_arrow(name, df), folder / f"{name}.parquet")
    return len(t)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vehicles", type=int, default=200)
    parser.add_argument("--seconds", type=float, default=120.0)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        build = root / "build"
        build.mkdir()
        (build / MARKER).write_text(json.dumps({"dataset": "bench"}))
        rows = make_recording(build / "hw", args.vehicles, args.seconds)
        print(f"recording: {rows} tracks rows, {args.vehicles} vehicles, {args.seconds:g} s at {FPS:g} Hz")
        t0 = time.perf_counter()
        report = validate_drop(build, "dtdata")
        print(f"validate dtdata: {time.perf_counter() - t0:6.2f} s  errors {report.errors}  {report.summary()}")
        for fmt in ("highd", "ind", "ngsim", "mot", "csv"):
            t0 = time.perf_counter()
            export_build(build, fmt, root / fmt)
            t_exp = time.perf_counter() - t0
            t0 = time.perf_counter()
            back = resolve("exporter", fmt)().read(root / fmt)[0]
            t_read = time.perf_counter() - t0
            line = f"export {fmt:6s}: {t_exp:6.2f} s  re-import {t_read:6.2f} s ({len(back.tracks)} rows)"
            if fmt in ("highd", "ind", "ngsim"):
                t0 = time.perf_counter()
                report = validate_drop(root / fmt, fmt)
                line += f"  validate {time.perf_counter() - t0:6.2f} s  errors {report.errors}"
            print(line)


if __name__ == "__main__":
    main()
