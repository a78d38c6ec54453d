"""Rendering speed against decoding speed of the same video.

Decodes a recording's source video (PyAV, frame threads, no conversion;
and, for comparison, with ``dtdata.video.decode.iter_frames``, which also turns
each frame into a BGR array as the build reads it) and renders it with
every default layer at the given output sizes, alternating the runs
``--rounds`` times so that a busy machine slows all of them alike. Prints,
for each, the median frames per second of wall time and the CPU time per
frame (all threads of the process), and the ratio render / decode of
both: on a machine shared with other work the CPU ratio is the steadier
figure.

``--parts`` then times the parts of a render one at a time, CPU per frame
(medians of the rounds): decoding alone, decoding and scaling to the
output size, drawing the default layers, and x264 encoding of the drawn
frames (held in memory for the purpose: keep ``--parts-frames`` small at 4K).

``--x264 'VARIANT;VARIANT;...'`` instead times x264 alone on those frames
with each variant of its options (e.g. ``threads=2``,
``x264-params=sliced-threads=1``, ``crf=26``), alternated, with the
resulting kB per frame.

Usage:
    python benchmarks/render.py RECORDING [--outputs default,scale=1,max-width=1280]
        [--rounds 3] [--preset ultrafast] [--crf 23] [--parts] [--x264 ';crf=26']

``--outputs``: ``default`` is ``dtdata render``'s default size (at most
1920 px wide), ``scale=F`` is ``--scale F`` and ``max-width=N`` is
``--max-width N``. RECORDING is a built recording folder whose manifest
names its video, e.g. the 4K DRIFT clip built with the recipe in
docs/benchmarks.md.
"""

from __future__ import annotations

import argparse
import io
import os
import statistics
import tempfile
import time
from fractions import Fraction
from pathlib import Path

import av

from dtdata.render.canvas import YuvCanvas
from dtdata.render.overlay import Overlay
from dtdata.render.recording import open_recording
from dtdata.render.video import (
    DEFAULT_LAYERS,
    draw_shapes,
    output_size,
    render_video,
    scaled_frames,
    yuv_planes,
)
from dtdata.video.decode import iter_frames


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
    """(frames per second, CPU ms per frame) of ``dtdata.video.decode.iter_frames``: decode to BGR arrays."""
    c0, t0 = time.process_time(), time.perf_counter()
    n = 0
    for _ in iter_frames(video, 0, frames):
        n += 1
    return n / (time.perf_counter() - t0), 1e3 * (time.process_time() - c0) / n


def parse_output(text: str) -> dict[str, float | int]:
    """``default`` -> {}, ``scale=0.5`` -> {"scale": 0.5}, ``max-width=1280`` -> {"max_width": 1280}."""
    if text == "default":
        return {}
    key, _, value = text.partition("=")
    if key == "scale":
        return {"scale": float(value)}
    if key == "max-width":
        return {"max_width": int(value)}
    raise SystemExit(f"--outputs: expected default, scale=F or max-width=N, got {text!r}")


def render_run(recording: Path, out: Path, size: dict[str, float | int], preset: str, crf: int) -> tuple[float, float, str]:
    """(frames per second, CPU ms per frame, size) of rendering the whole recording."""
    c0 = time.process_time()
    r = render_video(recording, out, preset=preset, crf=crf, **size)  # type: ignore[arg-type]
    cpu = 1e3 * (time.process_time() - c0) / r.frames
    return r.fps, cpu, f"{r.width}x{r.height}, {out.stat().st_size / 1e6:.1f} MB"


def parts_run(recording: Path, size: dict[str, float | int], frames: int, preset: str, crf: int) -> dict[str, float]:
    """CPU ms per frame of each part of a render, timed one at a time on ``frames`` frames."""
    rec = open_recording(recording)
    video = rec.video_path
    assert video is not None
    overlay = Overlay.from_recording(rec)
    cpu: dict[str, float] = {}
    c0 = time.process_time()
    decode_run(video, frames)
    cpu["decode"] = 1e3 * (time.process_time() - c0) / frames
    with av.open(str(video)) as c:
        width, height = c.streams.video[0].codec_context.width, c.streams.video[0].codec_context.height
    w, h = output_size(width, height, **size)  # type: ignore[arg-type]
    c0 = time.process_time()
    with av.open(str(video)) as c:
        held = list(scaled_frames(c, 0, frames, w, h))
    cpu["decode + scale"] = 1e3 * (time.process_time() - c0) / frames
    cpu["scale"] = cpu["decode + scale"] - cpu["decode"]
    c0 = time.process_time()
    for k, frame in enumerate(held):
        draw_shapes(YuvCanvas(*yuv_planes(frame)), overlay.frame(k), DEFAULT_LAYERS, w / width)
    cpu["draw"] = 1e3 * (time.process_time() - c0) / frames
    cpu["encode"] = encode_run(held, {"crf": str(crf), "preset": preset})[0]
    return cpu


def encode_run(frames: list[av.VideoFrame], options: dict[str, str]) -> tuple[float, float]:
    """(CPU ms per frame, kB per frame) of x264-encoding ``frames`` into an in-memory MP4."""
    buf = io.BytesIO()
    c0 = time.process_time()
    with av.open(buf, mode="w", format="mp4") as out:
        st = out.add_stream("libx264", rate=Fraction(30))
        st.width, st.height, st.pix_fmt = frames[0].width, frames[0].height, "yuv420p"
        st.options = options
        st.codec_context.thread_type = "AUTO"
        for k, frame in enumerate(frames):
            frame.pts, frame.time_base = k, Fraction(1, 30)
            for packet in st.encode(frame):
                out.mux(packet)
        for packet in st.encode():
            out.mux(packet)
    return 1e3 * (time.process_time() - c0) / len(frames), len(buf.getvalue()) / 1e3 / len(frames)


def x264_runs(recording: Path, size: dict[str, float | int], frames: int, variants: list[str], base: dict[str, str], rounds: int) -> None:
    """Print CPU ms and kB per frame of x264 with each ``x264-params`` variant, alternated ``rounds`` times."""
    rec = open_recording(recording)
    assert rec.video_path is not None
    with av.open(str(rec.video_path)) as c:
        width, height = c.streams.video[0].codec_context.width, c.streams.video[0].codec_context.height
        w, h = output_size(width, height, **size)  # type: ignore[arg-type]
        held = list(scaled_frames(c, 0, frames, w, h))
    res: dict[str, list[tuple[float, float]]] = {v: [] for v in variants}
    for _ in range(rounds):
        for v in variants:
            opts = dict(base)
            for item in filter(None, v.split("/")):
                key, _, value = item.partition("=")
                opts[key] = value
            res[v].append(encode_run(held, opts))
    print(f"x264 at {w}x{h}, {frames} frames, {rounds} rounds, medians; base options {base}")
    for v, runs in res.items():
        c = statistics.median(r[0] for r in runs)
        kb = statistics.median(r[1] for r in runs)
        print(f"  {v or '(base)':<48} CPU {c:5.1f} ms/frame  {kb:6.1f} kB/frame")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("recording", type=Path)
    ap.add_argument("--outputs", default="default,scale=1", help="output sizes: default, scale=F, max-width=N")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--preset", default="ultrafast")
    ap.add_argument("--crf", type=int, default=23)
    ap.add_argument("--parts", action="store_true", help="also time decode, scale, draw and encode one at a time")
    ap.add_argument("--parts-frames", type=int, default=60)
    ap.add_argument(
        "--x264",
        default=None,
        help="time x264 alone instead, on --parts-frames frames at the first output size, with each of these "
        "';'-separated variants of options ('/'-separated key=value, e.g. 'crf=26;x264-params=sliced-threads=1'; "
        "an empty variant is the base: --preset, --crf)",
    )
    args = ap.parse_args()
    rec = open_recording(args.recording)
    video = rec.video_path
    assert video is not None and video.is_file(), f"{args.recording}: video not found"
    frames = rec.num_frames or 0
    outputs = args.outputs.split(",")
    sizes_of = {o: parse_output(o) for o in outputs}
    if args.x264 is not None:
        base = {"crf": str(args.crf), "preset": args.preset}
        x264_runs(args.recording, sizes_of[outputs[0]], args.parts_frames, args.x264.split(";"), base, args.rounds)
        return
    keys = ["decode", "iter_frames"] + [f"render {o}" for o in outputs]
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
            for i, o in enumerate(outputs):
                k = f"render {o}"
                f, c, sizes[k] = render_run(args.recording, Path(tmp) / f"r{i}.mp4", sizes_of[o], args.preset, args.crf)
                fps[k].append(f)
                cpu[k].append(c)
    med_f = {k: statistics.median(v) for k, v in fps.items()}
    med_c = {k: statistics.median(v) for k, v in cpu.items()}
    print(
        f"video {video.name}, {frames} frames; {os.cpu_count()} cpus; preset {args.preset}, crf {args.crf}; "
        f"{args.rounds} rounds, medians"
    )
    width = max(len(k) for k in keys)
    print(f"{'':<{width}} {'frames/s':>9} {'x decode':>9} {'CPU ms/frame':>13} {'x decode (CPU)':>15}")
    for k in keys:
        runs = ", ".join(f"{v:.1f}" for v in fps[k])
        cruns = ", ".join(f"{v:.1f}" for v in cpu[k])
        print(
            f"{k:<{width}} {med_f[k]:9.1f} {med_f[k] / med_f['decode']:9.2f} {med_c[k]:13.1f} "
            f"{med_c['decode'] / med_c[k]:15.2f}   {sizes.get(k, '')} (runs: {runs} frames/s; {cruns} CPU ms)"
        )
    if args.parts:
        for o in outputs:
            runs = [parts_run(args.recording, sizes_of[o], args.parts_frames, args.preset, args.crf) for _ in range(args.rounds)]
            med = {k: statistics.median(r[k] for r in runs) for k in runs[0]}
            print(f"parts of render {o}, CPU ms/frame, {args.parts_frames} frames: " + ", ".join(f"{k} {v:.1f}" for k, v in med.items()))


if __name__ == "__main__":
    main()
