"""Tracking benchmarks: trackers by altitude, view and density; tracker-only speed.

Study (the same detections for every tracker)::

    python benchmarks/tracking.py study --altitudes 30 50 80 --views top-down oblique \\
        --densities light moderate dense --seconds 6

renders each synthetic flight once (cached under ``--cache``), registers it
and runs the built-in motion detector once per frame, feeds every tracker the
same detections (and the same reference-aligned frame, for the appearance
tracker), maps the tracked boxes back to frame pixels and scores them
against the flight's ``gt.txt`` with ``dtdata evaluate tracks`` metrics (IoU
0.5, image space). Prints a Markdown table.

Speed (tracker only, synthetic boxes, ``update`` time per frame)::

    python benchmarks/tracking.py speed --objects 50 300 --frames 300

compares dtdata's ByteTrack with the ``trackers`` package's ByteTrack
(installed only in the benchmark environment, never a dtdata dependency) on
the same detections in the same process.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from dtdata.detect.motion import MotionDetector
from dtdata.geometry.calibrate import fit_homography
from dtdata.recipe import load_recipe
from dtdata.stages.common import noop
from dtdata.stages.frames import frame_range, register_frames
from dtdata.track import make_tracker
from dtdata.track.evaluation import evaluate_tracks
from dtdata.track.readers import TrackRows, read_tracks
from dtdata.video.background import median_background
from dtdata.video.decode import iter_frames, probe
from dtdata.video.warp import box_to_frame, valid_mask, warp

TRACKERS: dict[str, dict[str, Any]] = {
    "sort": {},
    "bytetrack": {},
    "ocsort": {},
    "deepsort": {},
}


def render(spec: dict[str, Any], cache: Path) -> Path:
    """Render a synthetic flight once; returns its folder (video.mp4, gt.txt, recipe.yaml)."""
    from dtdata.synth import render_flight
    from dtdata.synth.spec import SynthSpec

    key = hashlib.sha256(json.dumps(spec, sort_keys=True).encode()).hexdigest()[:10]
    out = cache / f"{spec['altitude']}m-{spec['view']}-{spec['density']}-{key}"
    if not (out / "recipe.yaml").is_file():
        render_flight(SynthSpec(**spec), out)
    return out


def track_flight(
    folder: Path, trackers: dict[str, dict[str, Any]], detector: dict[str, Any] | None = None
) -> tuple[dict[str, TrackRows], dict[str, float], int]:
    """Detect once per frame, run every tracker; returns rows (frame pixels), seconds per tracker, detections.

    ``detector`` overrides the recipe's detector settings (as a recipe ``detector`` block would).
    """
    import dataclasses

    flight = load_recipe(folder / "recipe.yaml").flights[0]
    if detector:
        det = dataclasses.replace(flight.settings.detector, **detector)
        flight = dataclasses.replace(flight, settings=dataclasses.replace(flight.settings, detector=det))
    video = folder / "video.mp4"
    info = probe(video)
    first, stop = frame_range(flight, info)
    transforms, samples, valid = register_frames(flight, video, info, first, stop, noop)
    background = median_background(samples, valid)
    del samples, valid
    d = flight.settings.detector
    detector = MotionDetector(
        background, threshold=d.threshold, min_area_px=d.min_area_px, max_area_fraction=d.max_area_fraction,
        morph_kernel_px=d.morph_kernel_px,
    )
    cal = fit_homography([g.pixel for g in flight.gcps], [g.world for g in flight.gcps])
    inst = {n: make_tracker(n.split(":")[0], p, to_ground=cal.to_ground) for n, p in trackers.items()}
    rows: dict[str, list] = {n: [] for n in trackers}
    secs = dict.fromkeys(trackers, 0.0)
    size = (info.width, info.height)
    n_dets = 0
    for i, img in iter_frames(video, first, stop):
        t = transforms[i - first]
        ref = warp(img, t, size)
        dets = detector.detect(ref, i, valid_mask(t, size))
        n_dets += len(dets)
        for n, tr in inst.items():
            t0 = time.perf_counter()
            rows[n].extend(tr.update(dets, image=ref))
            secs[n] += time.perf_counter() - t0
    out = {}
    for n, rs in rows.items():
        # Back to each frame's own pixels, where gt.txt is.
        framed = [(r[0], r[1], box_to_frame(r[2], transforms[r[0] - first].H), r[3]) for r in rs]
        out[n] = TrackRows.from_tracker(framed, n)
    return out, secs, n_dets


def study(args: argparse.Namespace) -> None:
    trackers = {n: TRACKERS[n] for n in args.trackers}
    print("| altitude | view | density | tracker | IDF1 | IDP | IDR | MOTA | HOTA | IDsw | ms/frame |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for alt in args.altitudes:
        for view in args.views:
            for dens in args.densities:
                spec = dict(
                    altitude=alt, view=view, density=dens, seconds=args.seconds, fps=30,
                    resolution=args.resolution, seed=args.seed,
                )
                folder = render(spec, args.cache)
                gt = read_tracks(folder / "gt.txt", "gt")
                det = {"threshold": args.threshold, "morph_kernel_px": args.morph_kernel}
                rows, secs, _ = track_flight(folder, trackers, det)
                nf = gt.df.frame.nunique()
                for n, r in rows.items():
                    m = evaluate_tracks(gt, r, min_visibility=args.min_visibility)
                    print(
                        f"| {alt:g} m | {view} | {dens} | {n} | {m['idf1']:.3f} | {m['idp']:.3f} | {m['idr']:.3f} "
                        f"| {m['mota']:.3f} | {m['hota']:.3f} | {m['num_switches']} | {1000 * secs[n] / nf:.2f} |",
                        flush=True,
                    )


def _scene(n_objects: int, frames: int, seed: int = 0) -> list[tuple[np.ndarray, np.ndarray]]:
    """Boxes of ``n_objects`` vehicles on a 3840x2160 frame, moving straight, with noise and misses."""
    rng = np.random.default_rng(seed)
    pos = rng.uniform([0, 0], [3840, 2160], (n_objects, 2))
    vel = rng.uniform(-12, 12, (n_objects, 2))
    size = rng.uniform([30, 14], [60, 26], (n_objects, 2))
    out = []
    for _ in range(frames):
        pos = pos + vel
        pos %= [3840, 2160]
        c = pos + rng.normal(0, 0.7, pos.shape)
        keep = rng.random(n_objects) > 0.05
        b = np.concatenate([c - size / 2, c + size / 2], 1)[keep]
        s = rng.uniform(0.3, 1.0, len(b))
        out.append((b, s))
    return out


def speed(args: argparse.Namespace) -> None:
    from dtdata.types import Detections

    try:
        import supervision as sv
        from trackers import ByteTrackTracker
    except ImportError:
        sys.exit("speed needs the `trackers` package in this environment: pip install trackers")
    print("| objects/frame | dtdata bytetrack ms/frame | trackers ByteTrack ms/frame | ratio (dtdata / trackers) |")
    print("|---|---|---|---|")
    for n in args.objects:
        scene = _scene(n, args.frames)
        best: dict[str, float] = {}
        for _ in range(args.repeat):
            # The same life cycle as the reference's defaults (30-frame buffer, 2 hits, 0.6 high score).
            ours = make_tracker("bytetrack", {"min_hits": 2, "max_age": 30, "high_score": 0.6})
            t0 = time.perf_counter()
            for f, (b, s) in enumerate(scene):
                ours.update(Detections(f, b, s, space="reference"))
            best["dtdata"] = min(best.get("dtdata", 1e9), time.perf_counter() - t0)
            ref = ByteTrackTracker()
            dets = [sv.Detections(xyxy=b.astype(np.float32), confidence=s.astype(np.float32), class_id=np.zeros(len(b), int)) for b, s in scene]
            t0 = time.perf_counter()
            for d in dets:
                ref.update(d)
            best["trackers"] = min(best.get("trackers", 1e9), time.perf_counter() - t0)
        a, b = (1000 * best[k] / args.frames for k in ("dtdata", "trackers"))
        print(f"| {n} | {a:.2f} | {b:.2f} | {a / b:.2f} |", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    s = sub.add_parser("study")
    s.add_argument("--altitudes", type=float, nargs="+", default=[30, 50, 80])
    s.add_argument("--views", nargs="+", default=["top-down", "oblique"])
    s.add_argument("--densities", nargs="+", default=["light", "moderate", "dense"])
    s.add_argument("--trackers", nargs="+", default=list(TRACKERS))
    s.add_argument("--seconds", type=float, default=6.0)
    s.add_argument("--resolution", default="1280x720")
    s.add_argument("--seed", type=int, default=1)
    s.add_argument("--min-visibility", type=float, default=0.0)
    s.add_argument("--threshold", type=float, default=30.0, help="detector.threshold")
    s.add_argument("--morph-kernel", type=int, default=3, help="detector.morph_kernel_px")
    s.add_argument("--cache", type=Path, default=Path("/tmp/dtdata-tracking-bench"))
    s.set_defaults(fn=study)
    p = sub.add_parser("speed")
    p.add_argument("--objects", type=int, nargs="+", default=[50, 300])
    p.add_argument("--frames", type=int, default=300)
    p.add_argument("--repeat", type=int, default=3)
    p.set_defaults(fn=speed)
    args = ap.parse_args()
    args.fn(args)


if __name__ == "__main__":
    main()
