"""GCPs from an orthophoto against the exact ground of synthetic flights.

Renders each flight with its orthophoto (``dtdata synth --orthophoto 0.1``:
the empty ground, lit as at another time of day), matches the reference
frame to it as ``georeference:`` does, fits the calibration to the GCPs it
finds, and compares that calibration's ground positions with the exact
one (the render's own marking-corner GCPs, noise-free) on a grid over the
part of the frame the road fills (rows below the top third in oblique views).

    python benchmarks/georeference.py
    python benchmarks/georeference.py --large   # one step against two (coarse, then fine)
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

from dtdata.geometry.calibrate import fit_homography
from dtdata.geometry.orthophoto import match_orthophoto, read_orthophoto
from dtdata.synth import SynthSpec, render_flight
from dtdata.video.decode import iter_frames


def run(
    work: Path, altitude: float, view: str, resolution: tuple[int, int], m_per_px: float,
    max_pixels: float = 16e6, seed: int = 1,
) -> dict:  # fmt: skip
    out = work / f"{altitude:g}m-{view}-{m_per_px:g}"
    if not (out / "orthophoto.tif").is_file():
        spec = SynthSpec(altitude=altitude, view=view, seconds=0.2, fps=5, resolution=resolution, seed=seed)
        render_flight(spec, out, orthophoto_m_per_px=m_per_px)
    ortho = read_orthophoto(out / "orthophoto.tif")
    ref = next(iter(iter_frames(out / "video.mp4", 0, 1)))[1]
    t0 = time.perf_counter()
    match = match_orthophoto(ref, ortho, max_pixels=max_pixels)
    seconds = time.perf_counter() - t0
    exact = yaml.safe_load((out / "recipe.yaml").read_text())["flights"][0]["gcps"]
    truth = fit_homography([g["pixel"] for g in exact], [g["world"] for g in exact])
    found = fit_homography([p for p, _ in match.gcps], [w for _, w in match.gcps])
    w, h = resolution
    top = h / 3 if view == "oblique" else 0
    grid = np.stack(np.meshgrid(np.linspace(0, w - 1, 24), np.linspace(top, h - 1, 14)), -1).reshape(-1, 2)
    err = np.hypot(*(found.to_ground(grid) - truth.to_ground(grid)).T)
    return {
        "flight": f"{altitude:g}m-{view}", "matches": match.matches, "inliers": match.inliers,
        "gcps": len(match.gcps), "coverage": match.coverage, "rms": float(np.sqrt(np.mean(err**2))),
        "max": float(err.max()), "seconds": seconds, "ortho_px": f"{ortho.image.shape[1]}x{ortho.image.shape[0]}",
    }  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--resolution", default="1920x1080")
    ap.add_argument("--orthophoto", type=float, default=0.1, help="orthophoto pixel size, m")
    ap.add_argument("--large", action="store_true", help="50 m oblique, 1280x720, a 0.03 m orthophoto in one step and in two")
    args = ap.parse_args()
    if args.large:
        print("| steps | orthophoto | matches | inliers | RMS error (m) | max error (m) | match time (s) |")
        print("|---|---|---|---|---|---|---|")
        with tempfile.TemporaryDirectory() as tmp:
            for label, mp in (("one", 1e9), ("two (2 Mpx)", 2e6)):
                r = run(Path(tmp), 50, "oblique", (1280, 720), 0.03, max_pixels=mp, seed=2)
                print(f"| {label} | {r['ortho_px']} | {r['matches']} | {r['inliers']} | {r['rms']:.3f} | "
                      f"{r['max']:.3f} | {r['seconds']:.1f} |", flush=True)
        return
    res = tuple(int(v) for v in args.resolution.split("x"))
    print(f"{args.resolution}, orthophoto {args.orthophoto:g} m a pixel\n")
    print("| flight | matches | inliers | GCPs | frame covered | RMS error (m) | max error (m) | match time (s) |")
    print("|---|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        for alt in (30, 50, 80):
            for view in ("top-down", "oblique"):
                r = run(Path(tmp), alt, view, res, args.orthophoto)
                print(f"| {r['flight']} | {r['matches']} | {r['inliers']} | {r['gcps']} | {r['coverage']:.0%} | "
                      f"{r['rms']:.3f} | {r['max']:.3f} | {r['seconds']:.1f} |", flush=True)


if __name__ == "__main__":
    main()
