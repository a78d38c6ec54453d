"""Calibration and stabilisation against synthetic truth, and stabilisation of real footage.

Prints Markdown tables for docs/benchmarks.md ("Calibration and stabilisation"):

* registration: median / 95th percentile / largest error of every frame's
  homography against the true camera motion (mean distance over a 12 x 12
  grid of the frame, reference pixels), per altitude and view;
* anchors: ground position of the true vehicle boxes (rendered boxes mapped
  to reference pixels with the true motion) by anchor rule, against the true
  footprint centres: bias (norm of the mean error) and RMSE;
* tracked: full builds (`anchor: auto`, i.e. footprint; and bottom-center
  for the bias comparison) evaluated against the truth: position RMSE of all
  matched rows, of rows whose detected box matches the true box (IoU >= 0.7,
  i.e. without detector failures), median, and the bias;
* gcp: 8 GCPs with 0.3 m of noise: reported leave-one-out RMS against the
  RMS error at 200 held-back check points measured with the same noise;
* lens: a flight re-rendered through a barrel-distorting lens, built
  without and with the lens model in the recipe;
* drift: stabilisation of ../shared/data/drift/od_small.mp4 (DRIFT dataset,
  AIxMobility Lab, CC BY 4.0) with its per-frame quality.

The tables in docs/benchmarks.md come from:

    python benchmarks/calibration.py --seconds 3 --resolution 1920x1080

Use --sections to run a subset (e.g. --sections registration gcp).
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
import pandas as pd
import yaml

import dtdata
from dtdata.evaluate import match_rows
from dtdata.geometry.calibrate import box_anchor, fit_homography, parallax_scale
from dtdata.geometry.ground import camera_from_calibration, footprint_centres
from dtdata.geometry.report import calibration_report
from dtdata.synth import SynthSpec, render_flight
from dtdata.synth.registration import registration_error_px, true_frame_homographies
from dtdata.vehicles import VEHICLE_DIMS_M
from dtdata.video.decode import iter_frames, probe
from dtdata.video.stabilize import Registrar

CASES = [(a, v) for v in ("top-down", "oblique") for a in (30, 50, 80)]
DRIFT = Path(__file__).resolve().parent.parent.parent / "shared" / "data" / "drift" / "od_small.mp4"


def _render(root: Path, altitude: int, view: str, seconds: float, resolution: tuple[int, int]) -> tuple[SynthSpec, Path]:
    spec = SynthSpec(altitude=altitude, view=view, seconds=seconds, resolution=resolution, seed=altitude, jitter=2.0)
    out = root / f"{view}-{altitude}"
    if not (out / "recipe.yaml").is_file():
        render_flight(spec, out)
    return spec, out


def registration(spec: SynthSpec, folder: Path) -> dict:
    truth = true_frame_homographies(spec)
    _, ref = next(iter_frames(folder / "video.mp4", 0, 1))
    reg = Registrar(ref)
    err, moved, deg = [], [], 0
    t0 = time.perf_counter()
    for i, img in iter_frames(folder / "video.mp4", 0, spec.num_frames):
        t = reg.register(img, i)
        deg += not t.ok
        err.append(registration_error_px(t.H, truth[i], spec.resolution))
        moved.append(registration_error_px(np.eye(3), truth[i], spec.resolution))
    dt = time.perf_counter() - t0
    return {
        "motion": max(moved),
        "median": float(np.median(err)),
        "p95": float(np.percentile(err, 95)),
        "max": float(np.max(err)),
        "degraded": deg,
        "fps": spec.num_frames / dt,
    }


def _truth_boxes_in_reference(spec: SynthSpec, folder: Path) -> pd.DataFrame:
    truth = true_frame_homographies(spec)
    t = pd.read_parquet(folder / "truth.parquet")
    t = t[t.visibility >= 0.999].copy()
    b = t[["bboxLeft", "bboxTop", "bboxWidth", "bboxHeight"]].to_numpy()
    out = np.empty((len(t), 4))
    for k, (f, (x, y, w, h)) in enumerate(zip(t.frame.to_numpy(), b, strict=True)):
        c = np.array([[x, y], [x + w, y], [x + w, y + h], [x, y + h]], float).reshape(-1, 1, 2)
        p = cv2.perspectiveTransform(c, truth[f]).reshape(-1, 2)
        out[k] = [p[:, 0].min(), p[:, 1].min(), p[:, 0].max(), p[:, 1].max()]
    t[["x1", "y1", "x2", "y2"]] = out
    return t


def _recipe_cal(folder: Path):
    flight = yaml.safe_load((folder / "recipe.yaml").read_text())["flights"][0]
    return fit_homography([g["pixel"] for g in flight["gcps"]], [g["world"] for g in flight["gcps"]])


def anchors(spec: SynthSpec, folder: Path) -> dict:
    t = _truth_boxes_in_reference(spec, folder)
    boxes = t[["x1", "y1", "x2", "y2"]].to_numpy()
    truth = t[["xCenter", "yCenter"]].to_numpy()
    cal = _recipe_cal(folder)
    cam = camera_from_calibration(cal, spec.resolution, spec.view, spec.altitude)
    w, h = spec.resolution
    nadir = np.array([(w - 1) / 2, (h - 1) / 2])
    centre = box_anchor(boxes, "center", spec.view)
    k = np.array([parallax_scale(VEHICLE_DIMS_M[c][2], spec.altitude) for c in t["class"]])[:, None]
    res = {}
    prior = np.array([VEHICLE_DIMS_M[c] for c in t["class"]])
    fit, _ = footprint_centres(cam, boxes, t.heading.to_numpy(), prior, cal.to_ground(centre))
    for name, g in (
        ("bottom-center", cal.to_ground(box_anchor(boxes, "bottom-center", spec.view))),
        ("center", cal.to_ground(centre if spec.view == "oblique" else nadir + (centre - nadir) * k)),
        ("footprint", fit),
    ):
        e = g - truth
        res[name] = (float(np.linalg.norm(e.mean(0))), float(np.sqrt(np.mean(np.sum(e**2, 1)))))
    res["rows"] = len(t)
    res["camera"] = (cam.height_m, cam.pitch_deg)
    return res


def _iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    x1, y1 = np.maximum(a[:, 0], b[:, 0]), np.maximum(a[:, 1], b[:, 1])
    x2, y2 = np.minimum(a[:, 2], b[:, 2]), np.minimum(a[:, 3], b[:, 3])
    inter = np.clip(x2 - x1, 0, None) * np.clip(y2 - y1, 0, None)
    area = lambda z: (z[:, 2] - z[:, 0]) * (z[:, 3] - z[:, 1])  # noqa: E731
    return inter / (area(a) + area(b) - inter)


def tracked(spec: SynthSpec, folder: Path, anchor: str, root: Path, scale: str = "1") -> dict:
    rec = yaml.safe_load((folder / "recipe.yaml").read_text())
    rec["dataset"]["output"] = str(root / f"build-{folder.name}-{anchor}-scale{scale}")
    f = rec["flights"][0]
    f.update(anchor=anchor, video=str(folder / "video.mp4"), truth=str(folder / "truth.parquet"))
    f.setdefault("detector", {})["scale"] = scale if scale == "auto" else float(scale)
    path = root / f"{folder.name}-{anchor}-scale{scale}.yaml"
    path.write_text(yaml.safe_dump(rec))
    res = dtdata.build(path)
    tracks, _, _ = dtdata.load(res.recordings[0].folder)
    gt = pd.read_parquet(folder / "truth.parquet")
    full = gt[gt.visibility >= 0.99]
    pred = tracks[tracks.bboxLeft.notna()]
    m = match_rows(pred, full, 2.0)
    p, t = pred.loc[m.pred_index], full.loc[m.truth_index]
    e = p[["xCenter", "yCenter"]].to_numpy() - t[["xCenter", "yCenter"]].to_numpy()
    pb = np.c_[p.bboxLeft, p.bboxTop, p.bboxLeft + p.bboxWidth, p.bboxTop + p.bboxHeight]
    tb = np.c_[t.bboxLeft, t.bboxTop, t.bboxLeft + t.bboxWidth, t.bboxTop + t.bboxHeight]
    whole = _iou(pb, tb) >= 0.7
    d = np.linalg.norm(e, axis=1)
    return {
        "rows": len(m),
        "rmse": float(np.sqrt(np.mean(d**2))),
        "rmse_whole": float(np.sqrt(np.mean(d[whole] ** 2))),
        "whole": float(whole.mean()),
        "median": float(np.median(d)),
        "bias": float(np.linalg.norm(e.mean(0))),
    }


def gcp_noise(spec: SynthSpec, trials: int = 200, noise_m: float = 0.3) -> dict:
    from dtdata.synth.render import reference_camera

    cam, _ = reference_camera(spec)
    w, h = spec.resolution
    rng = np.random.default_rng(0)
    ratios = []
    reported, true, plane = [], [], []
    for _ in range(trials):
        px = rng.uniform([0.05 * w, 0.3 * h], [0.95 * w, 0.95 * h], size=(8, 2))
        world = cam.image_to_ground(px) + rng.normal(0, noise_m, (8, 2))
        cal = fit_homography(px, world)
        rep = calibration_report("b", "b", cal, None, spec.resolution)
        cpx = rng.uniform([0.05 * w, 0.3 * h], [0.95 * w, 0.95 * h], size=(200, 2))
        exact = cam.image_to_ground(cpx)
        measured = exact + rng.normal(0, noise_m, (200, 2))
        err = float(np.sqrt(np.mean(np.sum((cal.to_ground(cpx) - measured) ** 2, 1))))
        plane.append(float(np.sqrt(np.mean(np.sum((cal.to_ground(cpx) - exact) ** 2, 1)))))
        reported.append(rep["looRmseM"])
        true.append(err)
        ratios.append(rep["looRmseM"] / err)
    r = np.array(ratios)
    return {
        "reported": float(np.median(reported)),
        "true": float(np.median(true)),
        "ratio": float(np.median(r)),
        "within2": float(np.mean((r > 0.5) & (r < 2.0))),
        "plane": float(np.median(plane)),
    }


def lens_run(root: Path, seconds: float, resolution: tuple[int, int]) -> None:
    """A flight seen through a barrel-distorting lens, built with and without the lens model."""
    from dtdata.geometry.lens import Lens
    from dtdata.synth.encode import VideoWriter
    from dtdata.video.decode import iter_frames as frames_of

    spec = SynthSpec(altitude=50, view="oblique", seconds=seconds, resolution=resolution, seed=7, jitter=1.0)
    src = root / "lens-ideal"
    if not (src / "recipe.yaml").is_file():
        render_flight(spec, src)
    K = json.loads(__import__("pyarrow.parquet", fromlist=["x"]).read_schema(src / "truth.parquet").metadata[b"dtdata.synth.camera"])["K"]
    K = np.array(K)
    dist = [-0.12, 0.03, 0.0, 0.0, 0.0]
    lens = Lens.from_values(K[0, 0], K[1, 1], K[0, 2], K[1, 2], dist)
    w, h = resolution
    gu, gv = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    ideal = lens.undistort(np.c_[gu.ravel(), gv.ravel()])
    map_x = ideal[:, 0].reshape(h, w).astype(np.float32)
    map_y = ideal[:, 1].reshape(h, w).astype(np.float32)
    out = root / "lens-distorted"
    out.mkdir(exist_ok=True)
    video = out / "video.mp4"
    if not video.is_file():
        with VideoWriter(video, resolution, spec.fps, 18) as wr:
            for _, img in frames_of(src / "video.mp4", 0, spec.num_frames):
                wr.write(cv2.remap(img, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE))
    rec = yaml.safe_load((src / "recipe.yaml").read_text())
    flight = rec["flights"][0]
    for g in flight["gcps"]:
        g["pixel"] = [round(float(x), 3) for x in lens.distort([g["pixel"]])[0]]
    camera = {"fx": float(K[0, 0]), "fy": float(K[1, 1]), "cx": float(K[0, 2]), "cy": float(K[1, 2]), "distortion": dist}
    print(f"\n### Lens distortion (k1 = {dist[0]}, k2 = {dist[1]}; 50 m oblique, {resolution[0]}x{resolution[1]}, {seconds:g} s)\n")
    print("| video | recipe | GCP residual RMS m | leave-one-out RMS m | position median m | position RMSE m | speed error median km/h |")
    print("|---|---|---|---|---|---|---|")
    from dtdata.evaluate import evaluate_kinematics

    for name, vid, cam, gcps in (
        ("ideal", src / "video.mp4", None, yaml.safe_load((src / "recipe.yaml").read_text())["flights"][0]["gcps"]),
        ("distorted", video, None, flight["gcps"]),
        ("distorted", video, camera, flight["gcps"]),
    ):
        r = {"dataset": {"name": "lens", "output": str(root / f"build-lens-{name}-{cam is not None}")}, "flights": [
            {"id": "l", "video": str(vid), "truth": str(src / "truth.parquet"), "altitude": 50, "view": "oblique", "gcps": gcps, **({"camera": cam} if cam else {})}]}
        path = root / f"lens-{name}-{cam is not None}.yaml"
        path.write_text(yaml.safe_dump(r))
        folder = dtdata.build(path).recordings[0].folder
        rep = json.loads((folder / "calibration.json").read_text())
        tr, _, _ = dtdata.load(folder)
        gt = pd.read_parquet(src / "truth.parquet")
        full = gt[gt.visibility >= 0.99]
        pred = tr[tr.bboxLeft.notna()]
        m = match_rows(pred, full, 2.0)
        d = np.linalg.norm(pred.loc[m.pred_index, ["xCenter", "yCenter"]].to_numpy() - full.loc[m.truth_index, ["xCenter", "yCenter"]].to_numpy(), axis=1)
        ev = evaluate_kinematics(folder)
        print(
            f"| {name} | {'camera block' if cam else 'no lens model'} | {rep['rmseM']:.3f} | {rep['looRmseM']:.3f} | "
            f"{np.median(d):.3f} | {np.sqrt(np.mean(d**2)):.3f} | {ev['speedErrorMedianKmh']:.2f} |"
        )


def drift(frames: int) -> None:
    if not DRIFT.is_file():
        print(f"\n{DRIFT} not found; skipping the real-footage run")
        return
    info = probe(DRIFT)
    _, ref = next(iter_frames(DRIFT, 0, 1))
    reg = Registrar(ref)
    rows = []
    t0 = time.perf_counter()
    for i, img in iter_frames(DRIFT, 0, min(frames, info.num_frames or frames)):
        t = reg.register(img, i)
        shift = float(np.hypot(t.H[0, 2], t.H[1, 2]))
        rows.append((i, t.ok, t.inliers, t.error_px, t.coverage, t.anchor, shift))
    dt = time.perf_counter() - t0
    df = pd.DataFrame(rows, columns=["frame", "ok", "inliers", "errorPx", "coverage", "anchor", "shiftPx"])
    print(f"\n### Real footage: {DRIFT.name} ({info.width}x{info.height}, {len(df)} frames, {dt:.1f} s, {len(df) / dt:.1f} frames/s)\n")
    print("| frames | degraded | inliers median (min) | error px median (max) | coverage median (min) | keyframes | largest shift px |")
    print("|---|---|---|---|---|---|---|")
    print(
        f"| {len(df)} | {int((~df.ok).sum())} | {df.inliers.median():.0f} ({df.inliers.min()}) | "
        f"{df.errorPx.median():.3f} ({df.errorPx.max():.3f}) | {df.coverage.median():.2f} ({df.coverage.min():.2f}) | "
        f"{sorted(set(df.anchor) - {0, -1}) or 'none'} | {df.shiftPx.max():.1f} |"
    )
    print("\n| frame | ok | inliers | error px | coverage | anchor | translation px |\n|---|---|---|---|---|---|---|")
    for r in df.iloc[:: max(1, len(df) // 12)].itertuples():
        print(f"| {r.frame} | {r.ok} | {r.inliers} | {r.errorPx:.3f} | {r.coverage:.2f} | {r.anchor} | {r.shiftPx:.1f} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=3.0)
    ap.add_argument("--resolution", default="1920x1080")
    ap.add_argument("--sections", nargs="*", default=["registration", "anchors", "tracked", "gcp", "lens", "drift"])
    ap.add_argument("--drift-frames", type=int, default=167)
    ap.add_argument("--detector-scale", default="1", help="detector.scale of the tracked builds: 1 (default), auto or a number.")
    ap.add_argument("--work", type=Path, default=None, help="Folder for renders and builds (default: a temp folder).")
    args = ap.parse_args()
    res = tuple(int(x) for x in args.resolution.lower().split("x"))
    root = args.work or Path(tempfile.mkdtemp(prefix="dtdata-calib-"))
    root.mkdir(parents=True, exist_ok=True)
    flights = {}
    if set(args.sections) & {"registration", "anchors", "tracked"}:
        for a, v in CASES:
            flights[(a, v)] = _render(root, a, v, args.seconds, res)
    if "registration" in args.sections:
        print(f"\n### Registration against the true camera motion ({args.resolution}, {args.seconds:g} s, jitter 2)\n")
        print("| altitude | view | camera motion px | median err px | p95 px | max px | degraded | frames/s |")
        print("|---|---|---|---|---|---|---|---|")
        for (a, v), (spec, folder) in flights.items():
            r = registration(spec, folder)
            print(f"| {a} m | {v} | {r['motion']:.1f} | {r['median']:.3f} | {r['p95']:.3f} | {r['max']:.3f} | {r['degraded']} | {r['fps']:.1f} |")
    if "anchors" in args.sections:
        print("\n### Ground point of the true vehicle boxes (bias = norm of the mean error; m)\n")
        print("| altitude | view | rows | bottom-center bias / RMSE | center bias / RMSE | footprint bias / RMSE | bias removed vs bottom-center | camera recovered (height m, pitch deg) |")
        print("|---|---|---|---|---|---|---|---|")
        for (a, v), (spec, folder) in flights.items():
            r = anchors(spec, folder)
            removed = 1 - r["footprint"][0] / r["bottom-center"][0]
            print(
                f"| {a} m | {v} | {r['rows']} | {r['bottom-center'][0]:.3f} / {r['bottom-center'][1]:.3f} | "
                f"{r['center'][0]:.3f} / {r['center'][1]:.3f} | {r['footprint'][0]:.3f} / {r['footprint'][1]:.3f} | "
                f"{removed:.0%} | {r['camera'][0]:.2f}, {r['camera'][1]:.2f} |"
            )
    if "tracked" in args.sections:
        print("\n### Tracked vehicles, full build (position error against the true footprint centre; m)\n")
        print("| altitude | view | anchor | matched rows | RMSE | RMSE, whole boxes (IoU >= 0.7) | share whole | median | bias |")
        print("|---|---|---|---|---|---|---|---|---|")
        for (a, v), (spec, folder) in flights.items():
            for anchor in ("auto", "bottom-center") if v == "oblique" else ("auto", "center"):
                r = tracked(spec, folder, anchor, root, args.detector_scale)
                print(
                    f"| {a} m | {v} | {anchor} | {r['rows']} | {r['rmse']:.3f} | {r['rmse_whole']:.3f} | "
                    f"{r['whole']:.0%} | {r['median']:.3f} | {r['bias']:.3f} |"
                )
    if "gcp" in args.sections:
        print("\n### GCPs with 0.3 m noise: reported leave-one-out RMS vs true error at held-back points (8 GCPs, 200 trials)\n")
        print("| altitude | view | reported LOO RMS m (median) | true RMS at held-back points m (median) | ratio (median) | trials within factor 2 | error of the fitted plane m (median) |")
        print("|---|---|---|---|---|---|---|")
        for a, v in CASES:
            spec = SynthSpec(altitude=a, view=v, resolution=res, seconds=1.0)
            r = gcp_noise(spec)
            print(f"| {a} m | {v} | {r['reported']:.3f} | {r['true']:.3f} | {r['ratio']:.2f} | {r['within2']:.0%} | {r['plane']:.3f} |")
    if "lens" in args.sections:
        lens_run(root, args.seconds, res)
    if "drift" in args.sections:
        drift(args.drift_frames)
    print(json.dumps({"work": str(root)}))


if __name__ == "__main__":
    main()
