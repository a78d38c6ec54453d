"""Kinematics, lanes and neighbours against exact synthetic truth: RTS smoother vs moving average.

Builds each synthetic flight with the default settings (smoothing: rts),
then again with smoothing: moving-average (registration, detection and
tracking come from the build's stage cache, so only kinematics and later
stages run again), and prints one Markdown row per flight and method with
`dtdata evaluate kinematics` metrics over tracks of at least 2 s. The table
in docs/accuracy.md comes from:

    python benchmarks/kinematics.py --seconds 8 --resolution 1280x720
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import yaml

import dtdata
from dtdata.evaluate import evaluate_kinematics

# (altitude m, view, density, seed). At 30 m a top-down view covers about
# 46 m of road, which free-flowing traffic crosses in under 2 s: the 30 m
# case uses dense (slower) traffic so that tracks of 2 s exist.
CASES = [
    (30, "top-down", "dense", 2),
    (45, "top-down", "moderate", 4),
    (60, "top-down", "moderate", 6),
    (50, "oblique", "moderate", 5),
]
METHODS = ("rts", "moving-average")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=8)
    ap.add_argument("--resolution", default="1280x720")
    ap.add_argument("--work", type=Path, default=None)
    ap.add_argument("--only", default=None, help="Run only the flights whose id contains this text.")
    ap.add_argument(
        "--jerk-std", type=float, nargs="+", default=None,
        help="Also build with these smoothing.jerk_std values (rts), to compare them.",
    )
    ap.add_argument(
        "--detector-scale", default=None,
        help="detector.scale of every build (default: the recipe default, 1); e.g. auto",
    )
    ap.add_argument(
        "--seed", type=int, default=None,
        help="Traffic seed of every flight, in place of each case's own (to see how much a flight's draw matters).",
    )
    ap.add_argument(
        "--methods", nargs="+", choices=METHODS, default=list(METHODS),
        help="Smoothing methods to build with (default: all).",
    )
    args = ap.parse_args()
    root = args.work or Path(tempfile.mkdtemp(prefix="dtdata-kin-"))
    root.mkdir(parents=True, exist_ok=True)
    print("| flight | smoothing | rows | speed RMSE (km/h) | accel. RMSE (m/s²) | position err. median (m) | lane id correct | preceding id correct |")
    print("|---|---|---|---|---|---|---|---|")
    scale: dict = {}
    if args.detector_scale is not None:
        value = args.detector_scale if args.detector_scale == "auto" else float(args.detector_scale)
        scale = {"detector": {"scale": value}}
    for altitude, view, density, seed in CASES:
        seed = seed if args.seed is None else args.seed
        fid = f"{altitude}m-{view}-{density}"
        if args.only and args.only not in fid:
            continue
        variants = [(m, {"method": m}) for m in args.methods]
        variants += [(f"rts, jerk_std {j:g}", {"method": "rts", "jerk_std": j}) for j in args.jerk_std or []]
        for method, smoothing in variants:
            recipe = root / f"{fid}-{method.replace(', ', '-').replace(' ', '')}.yaml"
            recipe.write_text(
                yaml.safe_dump(
                    {
                        "dataset": {"name": "kinematics", "output": "out"},
                        "defaults": {"smoothing": smoothing, **scale},
                        "flights": [
                            {
                                "id": fid,
                                "synthetic": {
                                    "altitude": altitude,
                                    "view": view,
                                    "seconds": args.seconds,
                                    "resolution": args.resolution,
                                    "density": density,
                                    "seed": seed,
                                },
                            }
                        ],
                    }
                )
            )
            res = dtdata.build(recipe, jobs=1, force=True)
            m = evaluate_kinematics(res.recordings[0].folder, min_track_seconds=2.0)
            print(
                f"| {fid} | {method} | {m['matchedRows']} | {m['speedRmseKmh']:.2f} | {m['accelerationRmse']:.2f} | "
                f"{m['positionErrorMedianM']:.2f} | {m['laneIdAccuracy']:.1%} | {m['precedingIdAccuracy']:.1%} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
