"""Built-in detector on real 4K footage: counts per frame and throughput vs decoding.

Reads ../shared/data/drift/od_small.mp4 (DRIFT dataset, AIxMobility Lab,
CC BY 4.0): 167 frames, 3840x2160, a hovering drone over a signalised
intersection. Frames are registered to frame 0 and the background is the
mode of 41 frames across the clip, as in `dtdata build`. The clip has
no GCPs, so no metric scale: blobs are filtered in pixels only.

    python benchmarks/detection_real.py --frames 0,40,80,120,160
    python benchmarks/detection_real.py --throughput 30

The throughput run times decoding alone and then decoding + warping +
detecting the same frames, and prints the ratio detect / decode.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import cv2

from dtdata import pipeline
from dtdata.detect.motion import MotionDetector, modal_background
from dtdata.recipe import DetectorSettings, Flight, Settings
from dtdata.video import iter_frames, probe

VIDEO = Path(__file__).resolve().parent.parent.parent / "shared" / "data" / "drift" / "od_small.mp4"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--video", type=Path, default=VIDEO)
    ap.add_argument("--frames", default="0,40,80,120,160", help="frames whose detections are counted")
    ap.add_argument("--throughput", type=int, default=0, help="time this many frames (0: skip)")
    ap.add_argument("--min-area-px", type=float, default=600.0)
    ap.add_argument("--save", type=Path, help="write annotated PNGs of the counted frames here")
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
    transforms, samples = pipeline._register(flight, args.video, info, 0, info.num_frames, lambda *a: None)
    background = modal_background(samples)
    del samples
    print(f"registration + background: {time.perf_counter() - t0:.1f} s for {len(transforms)} frames")
    wanted = {int(x) for x in args.frames.split(",") if x}
    size = (info.width, info.height)

    def detector() -> MotionDetector:
        return pipeline._make_detector(flight, info, background, None, None)

    det = detector()
    print("| frame | detections |")
    print("|---|---|")
    for i, img in iter_frames(args.video, 0, info.num_frames):
        t = transforms[i]
        warped = pipeline._warp(img, t, size)
        d = det.detect(warped, i, pipeline._valid_mask(t, size))
        if i in wanted:
            print(f"| {i} | {len(d)} |")
            if args.save:
                args.save.mkdir(parents=True, exist_ok=True)
                out = warped.copy()
                for b in d.boxes.astype(int):
                    cv2.rectangle(out, (b[0], b[1]), (b[2], b[3]), (0, 0, 255), 4)
                cv2.imwrite(str(args.save / f"od_{i:03d}.png"), cv2.resize(out, (1920, 1080)))
    if args.throughput:
        n = args.throughput
        t0 = time.perf_counter()
        for _ in iter_frames(args.video, 0, n):
            pass
        decode = time.perf_counter() - t0
        det = detector()
        t0 = time.perf_counter()
        for i, img in iter_frames(args.video, 0, n):
            t = transforms[i]
            det.detect(pipeline._warp(img, t, size), i, pipeline._valid_mask(t, size))
        total = time.perf_counter() - t0
        detect = total - decode
        print(
            f"{n} frames 4K: decode {decode / n * 1000:.0f} ms/frame, warp+detect {detect / n * 1000:.0f} ms/frame, "
            f"ratio detect/decode {detect / decode:.2f}; detector throughput {n / detect:.2f} frames/s"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
