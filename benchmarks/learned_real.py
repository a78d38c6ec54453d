"""The learned detector on real 4K frames: precision, recall, classes, headings, speed, and the sites it never saw.

Reads ../shared/data/drift (DRIFT dataset, AIxMobility Lab, CC BY 4.0):

- ``frame/A_frame_0027`` (the test frame, never trained on): precision and
  recall at IoU 0.5, axis-aligned and oriented, class-agnostic; the
  per-class confusion table; the centre, length and width errors of
  the matched boxes in pixels; recall on the vehicles that have no box at
  IoU >= 0.5 in the training frame ``A_frame_0000`` (the ones the model
  cannot have memorised); headings within 10 degrees (modulo 180);
- ``od_small.mp4``: the model's time per 4K frame and a decode-detect
  pass side by side with decoding alone (``--throughput N`` frames);
- ``od_small.mp4`` again (``--parts N``): the milliseconds of a frame
  spent resizing, in the network and decoding the heads; (``--build DIR``)
  a whole build with ``detector: learned`` (GCPs of a plain 0.083 m/px
  scale) beside decoding the file, with its tracks and stage times;
- ``sites/Site[B-I].jpg`` (``--sites DIR``): the detections drawn on the
  eight sites, one sheet ``DIR/learned_sites.jpg``, for looking at (no labels).

The scale comes from the cars' length in pixels: 54 px in these frames
(``--car-px``), as the build takes it from the ground sampling distance.

    python benchmarks/learned_real.py
    python benchmarks/learned_real.py --throughput 20 --sites docs/img
    python benchmarks/learned_real.py --parts 10 --build /tmp/od-learned
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import cv2
import numpy as np

from dtdata.boxes import oriented_to_corners
from dtdata.detect.learned import LearnedDetector
from dtdata.detect.metrics import (
    FrameBoxes,
    confusion_table,
    evaluate_detections,
    heading_errors,
    heading_summary,
)
from dtdata.formats.labels import read_labels

DRIFT = Path(__file__).resolve().parent.parent.parent / "shared" / "data" / "drift"
NAMES = ["bus", "car", "truck"]


def _truth(name: str):  # noqa: ANN202
    return read_labels(DRIFT / "frame" / f"{name}.txt", "yolo-obb", (3840, 2160), NAMES)


def _frame(det, gt, ignore=None) -> FrameBoxes:  # noqa: ANN001
    return FrameBoxes(
        pred=det.boxes, pred_scores=det.scores, pred_labels=det.labels,
        gt=gt.boxes, gt_labels=gt.labels, gt_ignore=np.zeros(len(gt), bool) if ignore is None else ignore,
        pred_oriented=det.oriented, gt_oriented=gt.oriented,
    )  # fmt: skip


def accuracy(det: LearnedDetector) -> dict:
    img = cv2.imread(str(DRIFT / "frame" / "A_frame_0027.jpg"))
    gt, train = _truth("A_frame_0027"), _truth("A_frame_0000")
    t0 = time.perf_counter()
    d = det.detect(img, 0, space="frame")
    seconds = time.perf_counter() - t0
    fb = _frame(d, gt)
    out = {"vehicles": len(gt), "detections": len(d), "seconds": round(seconds, 3), "scale": round(det.scale, 4)}
    for kind in ("axis", "oriented"):
        m = evaluate_detections([fb], iou_kind=kind, class_aware=False)["all"]
        out[kind] = {"precision": round(m.precision, 4), "recall": round(m.recall, 4), "ap50": round(m.ap50, 4)}
    # Vehicles the training frame does not hold (no training box at IoU >= 0.5).
    from dtdata.boxes import iou_matrix

    seen = iou_matrix(gt.boxes, train.boxes).max(axis=1) >= 0.5 if len(train) else np.zeros(len(gt), bool)
    m_new = evaluate_detections([_frame(d, gt, ignore=seen)], class_aware=False)["all"]
    out["new_vehicles"] = {"count": int((~seen).sum()), "recall": round(m_new.recall, 4)}
    out["geometry"] = box_geometry(d, gt)
    out["confusion"] = confusion_table([fb], 0.5, "axis").to_dict()
    out["heading"] = heading_summary(heading_errors([fb], 0.5, "axis"), 10.0)
    return out


def box_geometry(det, gt) -> dict:  # noqa: ANN001
    """Centre, length and width errors (px) of the matched boxes (one to one, axis IoU >= 0.5)."""
    from scipy.optimize import linear_sum_assignment

    from dtdata.boxes import iou_matrix

    iou = iou_matrix(det.boxes, gt.boxes)
    rows, cols = linear_sum_assignment(-iou)
    ok = iou[rows, cols] >= 0.5
    p, g = det.oriented[rows[ok]], gt.oriented[cols[ok]]
    centre = np.hypot(p[:, 0] - g[:, 0], p[:, 1] - g[:, 1])
    r = lambda a: round(float(a), 2)  # noqa: E731
    return {
        "matched": int(ok.sum()), "centre_px_median": r(np.median(centre)), "centre_px_p90": r(np.percentile(centre, 90)),
        "length_px_median_error": r(np.median(p[:, 2] - g[:, 2])), "width_px_median_error": r(np.median(p[:, 3] - g[:, 3])),
        "length_px_median_abs_error": r(np.median(np.abs(p[:, 2] - g[:, 2]))),
    }  # fmt: skip


def throughput(det: LearnedDetector, n: int) -> dict:
    from dtdata.video.decode import iter_frames

    video = DRIFT / "od_small.mp4"
    t0 = time.perf_counter()
    for _ in iter_frames(video, 0, n):
        pass
    decode = time.perf_counter() - t0
    t0 = time.perf_counter()
    model = 0.0
    for _, frame in iter_frames(video, 0, n):
        t1 = time.perf_counter()
        det.detect(frame, 0, space="frame")
        model += time.perf_counter() - t1
    both = time.perf_counter() - t0
    return {
        "frames": n, "decode_s_per_frame": round(decode / n, 4), "detect_s_per_frame": round(model / n, 4),
        "decode_and_detect_s_per_frame": round(both / n, 4), "ratio_to_decode": round(both / decode, 2),
    }  # fmt: skip


#: Six GCPs of a plain scale for od_small.mp4: 0.083 m a pixel, so a 4.5 m car is 54 px long as in DRIFT's frames.
OD_GCPS = [
    {"pixel": [200, 200], "world": [0.0, 0.0]}, {"pixel": [3600, 200], "world": [283.3, 0.0]},
    {"pixel": [3600, 1900], "world": [283.3, -141.7]}, {"pixel": [200, 1900], "world": [0.0, -141.7]},
    {"pixel": [1900, 1050], "world": [141.7, -70.8]}, {"pixel": [1000, 1500], "world": [66.7, -108.3]},
]  # fmt: skip


def parts(det: LearnedDetector, n: int) -> dict:
    """Milliseconds a 4K frame of od_small.mp4 spends resized and converted to the input, in the network, and on the heads."""
    from dtdata.detect.learned.decode import decode_heads, suppress
    from dtdata.video.decode import iter_frames

    t = {"resize_and_convert": 0.0, "network": 0.0, "heads": 0.0}
    for _, frame in iter_frames(DRIFT / "od_small.mp4", 0, n):
        h, w = frame.shape[:2]
        t0 = time.perf_counter()
        img = cv2.resize(frame, (round(w * det.scale), round(h * det.scale)), interpolation=cv2.INTER_AREA)
        img = cv2.copyMakeBorder(img, 0, -img.shape[0] % 16, 0, -img.shape[1] % 16, cv2.BORDER_CONSTANT)
        blob = np.ascontiguousarray(img[..., ::-1].transpose(2, 0, 1)[None], np.float32) / 255.0
        t1 = time.perf_counter()
        heads = det.session.run(None, {det.input_name: blob})[0][0]
        t2 = time.perf_counter()
        b, sc, _ = decode_heads(heads, len(det.classes), det.stride, det.score_threshold)
        suppress(b, sc)
        t3 = time.perf_counter()
        t["resize_and_convert"] += t1 - t0
        t["network"] += t2 - t1
        t["heads"] += t3 - t2
    return {k: round(v / n * 1000, 1) for k, v in t.items()}


def build(work: Path) -> dict:
    """od_small.mp4 built with detector learned (GCPs :data:`OD_GCPS`) beside decoding it, in one run."""
    import subprocess

    import pandas as pd
    import yaml

    from dtdata.video.decode import iter_frames

    video = DRIFT / "od_small.mp4"
    flight = {"id": "od_small", "video": str(video), "altitude": 250, "view": "top-down",
              "detector": {"name": "learned"}, "gcps": OD_GCPS}  # fmt: skip
    recipe = work / "recipe.yaml"
    recipe.write_text(yaml.safe_dump({"dataset": {"name": "drift-learned", "output": "build"}, "flights": [flight]}))
    t0 = time.perf_counter()
    n = sum(1 for _ in iter_frames(video, 0, None))
    decode = time.perf_counter() - t0
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "dtdata.cli", "-q", "build", str(recipe), "--force"], check=True)
    seconds = time.perf_counter() - t0
    rec = work / "build" / "od_small"
    meta = pd.read_parquet(rec / "tracksMeta.parquet")
    timings = json.loads((rec / "manifest.json").read_text())["timings"]
    return {
        "frames": n, "decode_s": round(decode, 1), "build_s": round(seconds, 1), "ratio": round(seconds / decode, 2),
        "tracks": len(meta), "stationary": int(meta.stationary.sum()), "timings": timings,
    }  # fmt: skip


def sites(det: LearnedDetector, out: Path) -> dict:
    out.mkdir(parents=True, exist_ok=True)
    counts = {}
    tiles = []
    for path in sorted((DRIFT / "sites").glob("Site*.jpg")):
        img = cv2.imread(str(path))
        d = det.detect(img, 0, space="frame")
        counts[path.stem] = len(d)
        pic = img.copy()
        for c in oriented_to_corners(d.oriented):
            cv2.polylines(pic, [np.round(c).astype(np.int32)], True, (0, 0, 255), 3, cv2.LINE_AA)
        small = cv2.resize(pic, (720, 405), interpolation=cv2.INTER_AREA)
        cv2.putText(small, f"{path.stem}: {len(d)}", (10, 30), cv2.FONT_HERSHEY_SIMPLEX, 0.9, (255, 255, 255), 2, cv2.LINE_AA)
        tiles.append(small)
    if tiles:
        rows = [np.hstack(tiles[i : i + 2]) for i in range(0, len(tiles) - 1, 2)]
        sheet = np.vstack(rows)
        cv2.putText(sheet, "DRIFT dataset, AIxMobility Lab (CC BY 4.0)", (10, sheet.shape[0] - 12), cv2.FONT_HERSHEY_SIMPLEX, 0.7, (255, 255, 255), 2, cv2.LINE_AA)
        cv2.imwrite(str(out / "learned_sites.jpg"), sheet, [cv2.IMWRITE_JPEG_QUALITY, 75])
    return counts


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", type=Path, default=None, help="model (default: the shipped one)")
    ap.add_argument("--car-px", type=float, default=54.0, help="car length in these frames, px")
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--throughput", type=int, default=0, help="time this many frames of od_small.mp4")
    ap.add_argument("--sites", type=Path, default=None, help="draw the eight sites' detections into this folder")
    ap.add_argument("--parts", type=int, default=0, help="time resizing, network and heads over this many frames")
    ap.add_argument("--build", type=Path, default=None, help="build od_small.mp4 with detector learned in this folder")
    args = ap.parse_args(argv)
    if not DRIFT.is_dir():
        print(f"{DRIFT} is absent: the DRIFT frames are needed", file=sys.stderr)
        return 1
    probe_det = LearnedDetector(args.model)
    det = LearnedDetector(args.model, scale=probe_det.car_px / args.car_px, threads=args.threads)
    result = {"model": str(det.path), "accuracy": accuracy(det)}
    if args.throughput:
        result["throughput"] = throughput(det, args.throughput)
    if args.parts:
        result["parts_ms"] = parts(det, args.parts)
    if args.sites is not None:
        result["sites"] = sites(det, args.sites)
    if args.build is not None:
        args.build.mkdir(parents=True, exist_ok=True)
        result["build"] = build(args.build)
    print(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
