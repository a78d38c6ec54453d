"""Rendering speed against decoding speed of the same video.

Decodes a recording's source video (PyAV, frame threads, no conversion)
and renders it with every default layer at the given output scales,
alternating the runs ``--rounds`` times so that a busy machine slows all
of them alike, and prints the median frames per second of each and the
ratio render / decode.

Usage:
    python benchmarks/render.py RECORDING [--scales 1,0.5] [--rounds 3] [--preset ultrafast]

RECORDING is a built recording folder whose manifest names its video,
e.g. the 4K DRIFT clip built with the recipe in docs/benchmarks.md.
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

import av

from dtdata.render.recording import open_recording
from dtdata.render.video import render_video


def decode_fps(video: Path, frames: int) -> float:
    """Frames per second of decoding ``frames`` frames (no colour conversion)."""
    t0 = time.perf_counter()
    n = 0
    with av.open(str(video)) as c:
        s = c.streams.video[0]
        s.thread_type = "AUTO"
        for _ in c.decode(s):
            n += 1
            if n >= frames:
                break
    return n / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("recording", type=Path)
    ap.add_argument("--scales", default="1,0.5")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--preset", default="ultrafast")
    args = ap.parse_args()
    rec = open_recording(args.recording)
    video = rec.video_path
    assert video is not None and video.is_file(), f"{args.recording}: video not found"
    frames = rec.num_frames or 0
    scales = [float(s) for s in args.scales.split(",")]
    results: dict[str, list[float]] = {"decode": []} | {f"render x{s:g}": [] for s in scales}
    sizes: dict[str, str] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(args.rounds):
            results["decode"].append(decode_fps(video, frames))
            for s in scales:
                out = Path(tmp) / f"r{s}.mp4"
                r = render_video(args.recording, out, scale=s, preset=args.preset)
                results[f"render x{s:g}"].append(r.fps)
                sizes[f"render x{s:g}"] = f"{r.width}x{r.height}, {out.stat().st_size / 1e6:.1f} MB"
    dec = statistics.median(results["decode"])
    print(f"video      {video.name}, {frames} frames; cpus {os.cpu_count()}; preset {args.preset}; {args.rounds} rounds")
    print(f"decode     {dec:7.1f} frames/s (median; runs: {', '.join(f'{v:.1f}' for v in results['decode'])})")
    for s in scales:
        k = f"render x{s:g}"
        med = statistics.median(results[k])
        runs = ", ".join(f"{v:.1f}" for v in results[k])
        print(f"{k:<10} {med:7.1f} frames/s = {med / dec:.2f} x decode ({sizes[k]}; runs: {runs})")


if __name__ == "__main__":
    main()
