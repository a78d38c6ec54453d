"""Lateral acceleration of simulated lane changes: `smoothing.lateral_jerk_std` against none.

A car at 25 m/s moves 3.5 m across in a smooth S (lateral acceleration a
cosine) within an 8 s track at 30 fps; its positions get Gaussian noise and
are smoothed with the default settings (`dtdata.dataset.kinematics.smooth_track`,
position noise 0.15 m, jerk 0.1 m/s³) and each lateral jerk asked for. One
Markdown row per lane-change duration and noise, with the RMSE of the
lateral acceleration over the track (median over noise seeds). The trade-off
quoted in docs/recipe.md comes from:

    python benchmarks/lane_changes.py
"""

from __future__ import annotations

import argparse

import numpy as np

from dtdata.dataset.kinematics import smooth_track
from dtdata.synth.traffic import cosine_lane_change

FPS = 30.0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--durations", type=float, nargs="+", default=[2.5, 4.0], help="lane-change durations, s")
    ap.add_argument("--noise", type=float, nargs="+", default=[0.03, 0.05], help="position noise, m")
    ap.add_argument("--lateral-jerk", type=float, nargs="+", default=[0.0, 1.0, 2.0], help="lateral_jerk_std values")
    ap.add_argument("--seeds", type=int, default=5)
    args = ap.parse_args()
    print("| duration (s) | noise (m) | " + " | ".join(f"lateral_jerk_std {j:g}" for j in args.lateral_jerk) + " |")
    print("|---|---|" + "---|" * len(args.lateral_jerk))
    for duration in args.durations:
        frames, xy, true_ay = cosine_lane_change(duration, FPS)
        for noise in args.noise:
            cells = []
            for jerk in args.lateral_jerk:
                errs = []
                for seed in range(args.seeds):
                    noisy = xy + np.random.default_rng(seed).normal(0, noise, xy.shape)
                    k = smooth_track(frames, noisy, FPS, lateral_jerk_std=jerk)
                    errs.append(np.sqrt(np.mean((k.ay - true_ay) ** 2)))
                cells.append(f"{np.median(errs):.2f}")
            print(f"| {duration:g} | {noise:g} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
