"""CPU time of the background from sampled frames: the modal background and the median.

Times `modal_background` and `median_background` on the same random frames
(the size of a 4K flight's reduced reference frame at the processing scale
0.375 by default, 41 samples as `background_frames`), best of --repeat
alternating rounds, in CPU seconds (all threads).

    python benchmarks/background.py
    python benchmarks/background.py --size 1280x720 --samples 41 --repeat 3

Run it with another checkout's `dtdata` on `PYTHONPATH` to compare versions.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from dtdata.video.background import median_background, modal_background


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--size", default="1440x810", help="WIDTHxHEIGHT of the frames")
    ap.add_argument("--samples", type=int, default=41)
    ap.add_argument("--repeat", type=int, default=2)
    args = ap.parse_args(argv)
    w, h = (int(v) for v in args.size.split("x"))
    rng = np.random.default_rng(0)
    frames = [rng.integers(0, 256, (h, w, 3), dtype=np.uint8) for _ in range(args.samples)]
    best = {"mode": float("inf"), "median": float("inf")}
    for _ in range(args.repeat):
        for name, build in (("mode", modal_background), ("median", median_background)):
            t = time.process_time()
            build(frames)
            best[name] = min(best[name], time.process_time() - t)
    print("| frames | samples | mode (s CPU) | median (s CPU) |\n|---|---|---|---|")
    print(f"| {w}x{h} | {args.samples} | {best['mode']:.2f} | {best['median']:.2f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
