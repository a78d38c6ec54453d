"""Accuracy of `dtdata build` against exact synthetic truth, over altitudes, views and densities.

Renders each synthetic flight, builds it with the default settings, and
prints one Markdown table row per flight with the metrics of
`dtdata evaluate kinematics`. The table in docs/accuracy.md comes from:

    python benchmarks/accuracy.py --seconds 8 --resolution 1280x720

and the learned detector's column from the same command with
``--detector learned``. Use --quick for a two-flight smoke run, --only to
pick flights by name.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import yaml

import dtdata
from dtdata.evaluate import evaluate_kinematics

CASES = [
    (30, "top-down", "light"),
    (50, "top-down", "light"),
    (50, "top-down", "moderate"),
    (50, "top-down", "dense"),
    (80, "top-down", "moderate"),
    (80, "top-down", "dense"),
    (50, "oblique", "moderate"),
    (80, "oblique", "moderate"),
]

COLUMNS = [
    ("trueVehicles", "true vehicles", "{:d}"),
    ("foundFraction", "found", "{:.1%}"),
    ("rowPrecision", "row precision", "{:.1%}"),
    ("positionErrorMedianM", "position err. median (m)", "{:.2f}"),
    ("speedErrorMedianKmh", "speed err. median (km/h)", "{:.2f}"),
    ("speedErrorP95Kmh", "speed err. p95 (km/h)", "{:.2f}"),
    ("speedBiasKmh", "speed bias (km/h)", "{:+.2f}"),
    ("speedRmseKmh", "speed RMSE (km/h)", "{:.2f}"),
]


def run_case(
    root: Path, altitude: int, view: str, density: str, seconds: float, resolution: str, seed: int,
    detector: str | None = None,
) -> dict:  # fmt: skip
    name = f"{altitude}m-{view}-{density}"
    recipe = root / f"{name}.yaml"
    flight: dict = {
        "id": name,
        "synthetic": {
            "altitude": altitude, "view": view, "density": density,
            "seconds": seconds, "resolution": resolution, "seed": seed,
        },
    }  # fmt: skip
    if detector:
        flight["detector"] = {"name": detector}
    recipe.write_text(
        yaml.safe_dump(
            {
                "dataset": {"name": "accuracy", "output": "out"},
                "flights": [flight],
            }
        )
    )
    t0 = time.perf_counter()
    dtdata.build(recipe)
    elapsed = time.perf_counter() - t0
    m = evaluate_kinematics(root / "out" / name)
    m["case"], m["seconds"] = name, elapsed
    return m


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=8.0)
    ap.add_argument("--resolution", default="1280x720")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--quick", action="store_true", help="two flights only")
    ap.add_argument("--only", help="only flights whose name contains this")
    ap.add_argument("--detector", help="detector name for every flight (default: the recipe default)")
    args = ap.parse_args()
    cases = CASES[2:3] + CASES[6:7] if args.quick else CASES
    if args.only:
        cases = [c for c in cases if args.only in f"{c[0]}m-{c[1]}-{c[2]}"]
    settings = f"detector {args.detector}" if args.detector else "default settings"
    print(f"{args.seconds:g} s at {args.resolution}, seed {args.seed}, {settings}\n")
    print("| flight | " + " | ".join(h for _, h, _ in COLUMNS) + " | build time (s) |")
    print("|---" * (len(COLUMNS) + 2) + "|")
    with tempfile.TemporaryDirectory() as tmp:
        for altitude, view, density in cases:
            m = run_case(Path(tmp), altitude, view, density, args.seconds, args.resolution, args.seed, args.detector)
            cells = [fmt.format(m[k]) for k, _, fmt in COLUMNS]
            print(f"| {m['case']} | " + " | ".join(cells) + f" | {m['seconds']:.1f} |", flush=True)


if __name__ == "__main__":
    main()
