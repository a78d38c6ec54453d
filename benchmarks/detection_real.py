"""Built-in detector on real 4K footage: counts per frame and throughput vs decoding.

Reads ../shared/data/drift/od_small.mp4 (DRIFT dataset, AIxMobility Lab,
CC BY 4.0): 167 frames, 3840x2160, a hovering drone over a signalised
intersection. Frames are registered to frame 0 and the background is the
mode of 41 frames across the clip, as in `dtdata build`. The clip has
no GCPs, so no metric scale: blobs are filtered in pixels only.

    python benchmarks/detection_real.py --frames 0,40,80,120,160
    python benchmarks/detection_real.py --throughput 30
    python benchmarks/detection_real.py --frames "" --throughput 60 --scale 1 0.5 0.25

The throughput run times decoding alone (full-resolution BGR frames) and
then decoding + warping + detecting the same frames, once per processing
scale (``detector.scale``; the clip has no calibration, so ``auto`` would be
1): below 1 the frames are scaled while decoding and warped into the reduced
reference frame, as in `dtdata build`. It prints both ratios to decoding.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import cv2

from dtdata.detect.motion import MotionDetector
from dtdata.recipe import DetectorSettings, Flight, Settings
from dtdata.stages.detection import detect_frames, make_detector
from dtdata.stages.frames import background_image, background_samples, register_frames
from dtdata.video.decode import iter_frames, probe
from dtdata.video.warp import scaled_size, valid_mask, warp

VIDEO = Path(__file__).resolve().parent.parent.parent / "shared" / "data" / "drift" / "od_small.mp4"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--video", type=Path, default=VIDEO)
    ap.add_argument("--frames", default="0,40,80,120,160", help="frames whose detections are counted")
    ap.add_argument("--throughput", type=int, default=0, help="time this many frames (0: skip)")
    ap.add_argument("--min-area-px", type=float, default=600.0)
    ap.add_argument("--save", type=Path, help="write annotated PNGs of the counted frames here")
    ap.add_argument("--scale", type=float, nargs="+", default=[1.0], help="processing scales for --throughput")
    args = ap.parse_args(argv)
    if not args.video.is_file():
        print(f"{args.video}: not found; this benchmark needs ../shared/data", file=sys.stderr)
        return 1
    info = probe(args.video)
    det_settings = DetectorSettings(min_area_px=args.min_area_px)
    flight = Flight(
        id="drift", index=0, altitude=100.0, view="top-down", settings=Settings(detector=det_settings), video=args.video
    )
    t0 = time.perf_counter()
    transforms, samples, valid = register_frames(flight, args.video, info, 0, info.num_frames, lambda *a: None)
    background = background_image(flight, samples, valid)
    del samples, valid
    print(f"registration + background: {time.perf_counter() - t0:.1f} s for {len(transforms)} frames")
    wanted = {int(x) for x in args.frames.split(",") if x}
    size = (info.width, info.height)

    def detector() -> MotionDetector:
        return make_detector(flight, info, background, None, None)

    det = detector()
    print("| frame | detections |")
    print("|---|---|")
    for i, img in iter_frames(args.video, 0, info.num_frames):
        t = transforms[i]
        warped = warp(img, t, size)
        d = det.detect(warped, i, valid_mask(t, size))
        if i in wanted:
            print(f"| {i} | {len(d)} |")
            if args.save:
                args.save.mkdir(parents=True, exist_ok=True)
                out = warped.copy()
                for b in d.boxes.astype(int):
                    cv2.rectangle(out, (b[0], b[1]), (b[2], b[3]), (0, 0, 255), 4)
                cv2.imwrite(str(args.save / f"od_{i:03d}.png"), cv2.resize(out, (1920, 1080)))
    if args.throughput:
        n = min(args.throughput, len(transforms))
        print("| scale | frames | decode (ms/frame) | decode + warp + detect (ms/frame) | ratio to decode | "
              "ratio (warp + detect) / decode | detector frames/s |")
        print("|---|---|---|---|---|---|---|")
        for scale in args.scale:
            _throughput(flight, args.video, info, transforms, background, scale, n)
    return 0


def _throughput(
    flight: Flight, video: Path, info: object, transforms: list, background: object, scale: float, n: int
) -> None:
    """Time decoding n frames, then decoding + warping + detecting them at a processing scale."""
    import dataclasses

    t0 = time.perf_counter()
    for _ in iter_frames(video, 0, n):
        pass
    decode = time.perf_counter() - t0
    f = dataclasses.replace(
        flight, settings=dataclasses.replace(flight.settings, detector=dataclasses.replace(flight.settings.detector, scale=scale))
    )
    if scale < 1.0:
        samples, valid = background_samples(f, video, info, 0, info.num_frames, scaled_size(info, scale))
        bg = background_image(f, samples, valid)
    else:
        bg = background
    det = make_detector(f, info, bg, None, None)
    t0 = time.perf_counter()
    for _ in detect_frames(det, video, info, transforms[:n], 0):
        pass
    total = time.perf_counter() - t0
    detect = total - decode
    print(f"| {scale:g} | {n} | {decode / n * 1000:.0f} | {total / n * 1000:.0f} | {total / decode:.2f} | "
          f"{detect / decode:.2f} | {n / detect:.1f} |", flush=True)


if __name__ == "__main__":
    raise SystemExit(main())
