"""Lane ids inferred on curved roads, against exact synthetic truth.

Builds synthetic flights of a 3+3-lane road curving at several radii (and a
straight one beside them), from video with the default recipe (motion
detector, no declared lanes), and prints one Markdown row per flight:
lanes found against the 6 of the road, lane id correct (a null where a true
lane exists counts as wrong) and the share of rows with a lane id, over the
rows matched to truth on tracks of at least 2 s (`dtdata evaluate
kinematics`). The table in docs/accuracy.md comes from:

    python benchmarks/lanes_curved.py --seconds 8
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import yaml

import dtdata
from dtdata.evaluate import evaluate_kinematics

# (radius m or None for straight, altitude m, view, seed)
CASES = [
    (150.0, 60, "top-down", 1),
    (250.0, 60, "top-down", 2),
    (400.0, 60, "top-down", 3),
    (600.0, 60, "top-down", 4),
    (None, 60, "top-down", 1),
    (150.0, 50, "oblique", 5),
    (400.0, 50, "oblique", 6),
]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=8)
    ap.add_argument("--resolution", default="1280x720")
    ap.add_argument("--density", default="moderate")
    ap.add_argument("--work", type=Path, default=None)
    ap.add_argument("--only", default=None, help="Run only the flights whose id contains this text.")
    args = ap.parse_args()
    root = args.work or Path(tempfile.mkdtemp(prefix="dtdata-lanes-"))
    root.mkdir(parents=True, exist_ok=True)
    print("| flight | lanes found (of 6) | lane id correct | rows with a lane id | rows | build (s) |")
    print("|---|---|---|---|---|---|")
    for radius, altitude, view, seed in CASES:
        road = {"road": "curved", "radius": radius} if radius else {}
        fid = f"{'R' + format(radius, 'g') if radius else 'straight'}-{altitude}m-{view}"
        if args.only and args.only not in fid:
            continue
        synth = {
            "altitude": altitude,
            "view": view,
            "resolution": args.resolution,
            "seconds": args.seconds,
            "density": args.density,
            "seed": seed,
            **road,
        }
        recipe = root / f"{fid}.yaml"
        recipe.write_text(
            yaml.safe_dump(
                {"dataset": {"name": "lanes-curved", "output": f"out-{fid}"}, "flights": [{"id": fid, "synthetic": synth}]},
                sort_keys=False,
            )
        )
        t0 = time.perf_counter()
        res = dtdata.build(recipe, jobs=1)
        took = time.perf_counter() - t0
        rec = res.recordings[0].folder
        m = evaluate_kinematics(rec, min_track_seconds=2.0)
        lanes = json.loads((rec / "manifest.json").read_text())["lanes"]["lanes"]
        print(
            f"| {fid} | {len(lanes)} | {m['laneIdAccuracy']:.1%} | {m['laneIdCoverage']:.1%} | "
            f"{m['matchedRows']} | {took:.0f} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
