"""Rendering speed against decoding speed of the same video.

Decodes a recording's source video (PyAV, frame threads, no conversion;
and, for comparison, with ``dtdata.video.iter_frames``, which also turns
each frame into a BGR array as the build reads it) and renders it with every default layer at the given output scales,
alternating the runs ``--rounds`` times so that a busy machine slows all
of them alike. Prints, for each, the median frames per second of wall time
and the CPU time per frame (all threads of the process), and the ratio
render / decode of both: on a machine shared with other work the CPU
ratio is the steadier figure.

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
from dtdata.video import iter_frames


def decode_run(video: Path, frames: int) -> tuple[float, float]:
    """(frames per second, CPU ms per frame) of decoding ``frames`` frames (no conversion)."""
    c0, t0 = time.process_time(), time.perf_counter()
    n = 0
    with av.open(str(video)) as c:
        s = c.streams.video[0]
        s.thread_type = "AUTO"
        for _ in c.decode(s):
            n += 1
            if n >= frames:
                break
    return n / (time.perf_counter() - t0), 1e3 * (time.process_time() - c0) / n


def iter_frames_run(video: Path, frames: int) -> tuple[float, float]:
    """(frames per second, CPU ms per frame) of ``dtdata.video.iter_frames``: decode to BGR arrays."""
    c0, t0 = time.process_time(), time.perf_counter()
    n = 0
    for _ in iter_frames(video, 0, frames):
        n += 1
    return n / (time.perf_counter() - t0), 1e3 * (time.process_time() - c0) / n


def render_run(recording: Path, out: Path, scale: float | None, preset: str, crf: int) -> tuple[float, float, str]:
    """(frames per second, CPU ms per frame, size) of rendering the whole recording (``scale`` None: default size)."""
    c0 = time.process_time()
    r = render_video(recording, out, scale=scale, preset=preset, crf=crf)
    cpu = 1e3 * (time.process_time() - c0) / r.frames
    return r.fps, cpu, f"{r.width}x{r.height}, {out.stat().st_size / 1e6:.1f} MB"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("recording", type=Path)
    ap.add_argument("--scales", default="default,1", help="output scales to render; 'default' is dtdata render's default size")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--preset", default="ultrafast")
    ap.add_argument("--crf", type=int, default=23)
    args = ap.parse_args()
    rec = open_recording(args.recording)
    video = rec.video_path
    assert video is not None and video.is_file(), f"{args.recording}: video not found"
    frames = rec.num_frames or 0
    scales = [None if s == "default" else float(s) for s in args.scales.split(",")]
    names = {s: "render" if s is None else f"render x{s:g}" for s in scales}
    keys = ["decode", "iter_frames"] + [names[s] for s in scales]
    fps: dict[str, list[float]] = {k: [] for k in keys}
    cpu: dict[str, list[float]] = {k: [] for k in keys}
    sizes: dict[str, str] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(args.rounds):
            f, c = decode_run(video, frames)
            fps["decode"].append(f)
            cpu["decode"].append(c)
            f, c = iter_frames_run(video, frames)
            fps["iter_frames"].append(f)
            cpu["iter_frames"].append(c)
            for s in scales:
                k = names[s]
                f, c, sizes[k] = render_run(args.recording, Path(tmp) / f"r{s}.mp4", s, args.preset, args.crf)
                fps[k].append(f)
                cpu[k].append(c)
    med_f = {k: statistics.median(v) for k, v in fps.items()}
    med_c = {k: statistics.median(v) for k, v in cpu.items()}
    print(
        f"video {video.name}, {frames} frames; {os.cpu_count()} cpus; preset {args.preset}, crf {args.crf}; "
        f"{args.rounds} rounds, medians"
    )
    print(f"{'':<11} {'frames/s':>9} {'x decode':>9} {'CPU ms/frame':>13} {'x decode (CPU)':>15}")
    for k in keys:
        runs = ", ".join(f"{v:.1f}" for v in fps[k])
        print(
            f"{k:<11} {med_f[k]:9.1f} {med_f[k] / med_f['decode']:9.2f} {med_c[k]:13.1f} "
            f"{med_c['decode'] / med_c[k]:15.2f}   {sizes.get(k, '')} (runs: {runs} frames/s)"
        )


if __name__ == "__main__":
    main()
