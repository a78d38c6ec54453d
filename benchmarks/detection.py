"""Built-in detector precision and recall at IoU 0.5 on synthetic flights.

Renders each flight (cached under --work), runs registration, the
background and the built-in detector exactly as `dtdata build` does, maps
the boxes back into each frame's pixels and matches them with the exact
truth boxes. Vehicles less than 90 % inside the image are ignored (neither
missed nor false). "moving" rows are truth rows with speed >= 0.5 m/s,
"stopped" rows those below.

    python benchmarks/detection.py                 # the full table
    python benchmarks/detection.py --quick         # two short flights
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

from dtdata.detect.metrics import FrameBoxes, evaluate_detections
from dtdata.geometry.calibrate import fit_homography
from dtdata.recipe import load_recipe
from dtdata.stages.detection import iter_detections
from dtdata.stages.frames import background_image, frame_range, register_frames
from dtdata.synth import SynthSpec, render_flight
from dtdata.video.decode import probe
from dtdata.video.warp import box_to_frame

STOP_SPEED = 0.5


def flights(quick: bool) -> list[tuple[str, SynthSpec]]:
    """The benchmark flights: name and spec."""
    if quick:
        return [
            (
                "30m-stop-small",
                SynthSpec(altitude=30, seconds=40, fps=2, resolution=(640, 360), seed=4, red_light=(2.0, 12.0)),
            ),
            ("50m-top", SynthSpec(altitude=50, seconds=8, fps=15, resolution=(1280, 720), seed=1)),
            ("50m-obl", SynthSpec(altitude=50, view="oblique", seconds=8, fps=15, resolution=(1280, 720), seed=1)),
        ]
    out = []
    for alt in (30, 50, 80):
        for view in ("top-down", "oblique"):
            if alt == 80 and view == "top-down":
                # The hardest case: cars of about 20 px in 4K.
                spec = SynthSpec(altitude=alt, view=view, seconds=6, fps=10, resolution=(3840, 2160), seed=2)
            else:
                spec = SynthSpec(altitude=alt, view=view, seconds=8, fps=15, resolution=(1920, 1080), seed=2)
            out.append((f"{alt}m-{view}", spec))
    for view in ("top-down", "oblique"):
        spec = SynthSpec(
            altitude=50, view=view, seconds=60, fps=10, resolution=(1280, 720), seed=3, red_light=(5.0, 20.0)
        )
        out.append((f"50m-{view}-stop", spec))
    return out


def run_flight(name: str, spec: SynthSpec, work: Path, overrides: dict | None = None) -> dict[str, float]:
    """Render (once), detect and score one flight."""
    key = f"{name}-{hashlib.sha256(json.dumps(spec.to_dict(), sort_keys=True).encode()).hexdigest()[:10]}"
    folder = work / key
    if not (folder / "recipe.yaml").is_file():
        render_flight(spec, folder)
    recipe = load_recipe(folder / "recipe.yaml")
    flight = recipe.flights[0]
    if overrides:
        det = dataclasses.replace(flight.settings.detector, **overrides)
        flight = dataclasses.replace(flight, settings=dataclasses.replace(flight.settings, detector=det))
    assert flight.video is not None
    info = probe(flight.video)
    first, stop = frame_range(flight, info)
    cal = fit_homography([g.pixel for g in flight.gcps], [g.world for g in flight.gcps])
    t0 = time.perf_counter()
    transforms, samples, valid = register_frames(flight, flight.video, info, first, stop, lambda *a: None, cal)
    background = background_image(flight, samples, valid)
    del samples, valid
    t1 = time.perf_counter()
    truth = pd.read_parquet(folder / "truth.parquet")
    by_frame = dict(tuple(truth.groupby("frame")))
    frames_all, frames_moving, frames_stopped = [], [], []
    for i, dets in iter_detections(flight, flight.video, info, transforms, background, None, first, cal):
        H = transforms[i - first].H
        boxes = np.array([box_to_frame(b, H) for b in dets.boxes]).reshape(-1, 4)
        labels = np.full(len(boxes), "vehicle", object)
        g = by_frame.get(i)
        if g is None:
            g = truth.iloc[:0]
        gt = np.stack(
            [g.bboxLeft, g.bboxTop, g.bboxLeft + g.bboxWidth, g.bboxTop + g.bboxHeight], axis=1
        ).reshape(-1, 4)
        ignore = g.visibility.to_numpy() < 0.9
        stopped = g.speed.to_numpy() < STOP_SPEED
        gl = np.full(len(gt), "vehicle", object)
        frames_all.append(FrameBoxes(boxes, dets.scores, labels, gt, gl, ignore))
        # Recall of a subset: the other subset is ignored, so it cannot be missed.
        frames_moving.append(FrameBoxes(boxes, dets.scores, labels, gt, gl, ignore | stopped))
        frames_stopped.append(FrameBoxes(boxes, dets.scores, labels, gt, gl, ignore | ~stopped))
    t2 = time.perf_counter()
    a = evaluate_detections(frames_all, class_aware=False)["all"]
    m = evaluate_detections(frames_moving, class_aware=False)["all"]
    s = evaluate_detections(frames_stopped, class_aware=False)["all"]
    return {
        "flight": name,
        "resolution": f"{spec.resolution[0]}x{spec.resolution[1]}",
        "frames": len(transforms),
        "gt": a.num_gt,
        "precision": a.precision,
        "recall": a.recall,
        "recall_moving": m.recall,
        "stopped_gt": s.num_gt,
        "recall_stopped": s.recall,
        "ap50": a.ap50,
        "register_s": round(t1 - t0, 2),
        "detect_s": round(t2 - t1, 2),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="two short 720p flights")
    ap.add_argument("--only", help="run only flights whose name contains this")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a detector setting")
    ap.add_argument("--work", type=Path, default=Path("/tmp/dtdata-bench-detection"))
    args = ap.parse_args(argv)
    overrides = {k: json.loads(v) for k, v in (item.split("=", 1) for item in args.set)}
    rows = []
    for name, spec in flights(args.quick):
        if args.only and args.only not in name:
            continue
        r = run_flight(name, spec, args.work, overrides)
        rows.append(r)
        print(json.dumps(r), file=sys.stderr)
    df = pd.DataFrame(rows)
    cols = list(df.columns)
    print("| " + " | ".join(cols) + " |")
    print("|" + "---|" * len(cols))
    for _, r in df.iterrows():
        print("| " + " | ".join(f"{v:.3f}" if isinstance(v, float) else str(v) for v in r) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
