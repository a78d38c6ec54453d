"""Build throughput and scaling: pipeline vs decode, memory vs clip length, --jobs speed-up.

Each part renders the synthetic flights it needs (once, into --work) and
prints Markdown table rows for docs/benchmarks.md:

    python benchmarks/build_scaling.py decode --resolution 3840x2160 --seconds 10 --repeat 3
    python benchmarks/build_scaling.py decode --resolution 3840x2160 --seconds 10 --repeat 1 --detector learned
    python benchmarks/build_scaling.py memory --resolution 1280x720 --altitude 30 --seconds 30 120
    python benchmarks/build_scaling.py jobs --flights 4 --seconds 4

``decode`` times decoding the rendered video to BGR frames (PyAV,
``dtdata.video.decode.iter_frames``) and the whole build of it, side by side and
alternating (``--repeat`` rounds; medians), with the CPU time of each
(all threads; the build's from its process), then prints the per-stage
timings of the last build (manifest.json). ``memory`` runs
each build in a fresh process and reports its peak resident memory.
``jobs`` builds the same flights with --jobs 1 and --jobs 2 and checks the
tables are byte-identical.
"""

from __future__ import annotations

import argparse
import json
import resource
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

import yaml

HERE = Path(__file__).resolve().parent


def _recipe(work: Path, name: str, flights: list[dict]) -> Path:
    path = work / f"{name}.yaml"
    path.write_text(yaml.safe_dump({"dataset": {"name": name, "output": f"out-{name}"}, "flights": flights}))
    return path


def _flight(fid: str, resolution: str, seconds: float, seed: int, altitude: float = 50, detector: str = "motion") -> dict:
    # The motion detector's processing scale is chosen from the calibration (detector.scale: auto),
    # as a user who wants speed sets it; its default is the full resolution. The learned detector
    # always takes its scale from the calibration.
    return {
        "id": fid,
        "synthetic": {"altitude": altitude, "view": "top-down", "resolution": resolution, "seconds": seconds,
                      "density": "moderate", "seed": seed},
        "detector": {"scale": "auto"} if detector == "motion" else {"name": detector},
    }


def _build_cli(recipe: Path, *args: str) -> float:
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "dtdata.cli", "-q", "build", str(recipe), *args], check=True)
    return time.perf_counter() - t0


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _fresh(recipe: Path) -> None:
    """Drop the recordings, stage and detection caches of a build; keep the rendered videos."""
    out = recipe.parent / yaml.safe_load(recipe.read_text())["dataset"]["output"]
    if not out.exists():
        return
    for p in out.iterdir():
        if p.name == ".cache":
            shutil.rmtree(p / "stages", ignore_errors=True)
            shutil.rmtree(p / "detections", ignore_errors=True)
        elif p.is_dir():
            shutil.rmtree(p)


def _render(recipe: Path) -> Path:
    """Render the recipe's synthetic flights into the build cache (once) and return the build folder."""
    from dtdata.pipeline import resolve_flight

    data = yaml.safe_load(recipe.read_text())
    for f in data["flights"]:
        resolve_flight(recipe, f["id"])
    return recipe.parent / data["dataset"]["output"]


def decode(args: argparse.Namespace) -> None:
    from dtdata.video.decode import iter_frames

    recipe = _recipe(args.work, f"decode-{args.detector}", [_flight("d1", args.resolution, args.seconds, 1, detector=args.detector)])
    out = _render(recipe)
    video = next((out / ".cache" / "synth").glob("d1-*/video.mp4"))
    rows = []
    for _ in range(args.repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        n = sum(1 for _ in iter_frames(video, 0, None))
        t_decode, c_decode = time.perf_counter() - t0, time.process_time() - c0
        _fresh(recipe)
        c0 = _children_cpu()
        t_build = _build_cli(recipe, "--jobs", "1")
        c_build = _children_cpu() - c0
        rows.append((t_decode, c_decode, t_build, c_build, t_build / t_decode))
        print(f"round: decode {t_decode:.1f} s ({c_decode:.1f} s CPU), build {t_build:.1f} s ({c_build:.1f} s CPU), "
              f"{t_build / t_decode:.2f}x", file=sys.stderr)
    td, cd, tb, cb, ratio = (statistics.median(c) for c in zip(*rows, strict=True))
    timings = json.loads((out / "d1" / "manifest.json").read_text())["timings"]
    print(f"| {args.resolution}, {args.seconds:g} s | {n} | {td:.1f} ({cd:.1f}) | {n / td:.1f} | {tb:.1f} ({cb:.1f}) | "
          f"{ratio:.2f}x | {cb / cd:.2f}x |")
    total = sum(timings.values())
    for stage, t in sorted(timings.items(), key=lambda kv: -kv[1]):
        print(f"| {stage} | {t:.2f} | {t / total:.0%} |")


def memory(args: argparse.Namespace) -> None:
    for seconds in args.seconds_list:
        recipe = _recipe(args.work, f"mem{int(seconds)}-{args.resolution}-{args.altitude:g}m",
                         [_flight("m1", args.resolution, seconds, 2, args.altitude)])
        _render(recipe)
        _fresh(recipe)
        code = (
            "import resource, sys, dtdata; dtdata.build(sys.argv[1], jobs=1); "
            "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)"
        )
        t0 = time.perf_counter()
        res = subprocess.run([sys.executable, "-c", code, str(recipe)], check=True, capture_output=True, text=True)
        peak_mb = int(res.stdout.strip().splitlines()[-1]) / 1024
        print(f"| {args.resolution}, {args.altitude:g} m | {seconds:g} s | {time.perf_counter() - t0:.0f} s | "
              f"{peak_mb:.0f} MB |", flush=True)


def jobs(args: argparse.Namespace) -> None:
    flights = [_flight(f"j{i}", args.resolution, args.seconds, 10 + i) for i in range(args.flights)]
    recipe = _recipe(args.work, "jobs", flights)
    out = _render(recipe)
    wall: dict[int, list[float]] = {1: [], 2: []}
    cpu: dict[int, list[float]] = {1: [], 2: []}
    tables = {}
    for r in range(args.repeat):
        for n in (1, 2) if r % 2 == 0 else (2, 1):
            _fresh(recipe)
            c0 = _children_cpu()
            wall[n].append(_build_cli(recipe, "--jobs", str(n)))
            cpu[n].append(_children_cpu() - c0)
            print(f"round {r + 1}: --jobs {n} {wall[n][-1]:.1f} s ({cpu[n][-1]:.1f} s CPU)", file=sys.stderr)
            tables[n] = {
                f"{f['id']}/{t}": (out / f["id"] / f"{t}.parquet").read_bytes()
                for f in flights
                for t in ("tracks", "tracksMeta", "recordingMeta")
            }
    same = tables[1] == tables[2]
    w1, w2 = statistics.median(wall[1]), statistics.median(wall[2])
    c1, c2 = statistics.median(cpu[1]), statistics.median(cpu[2])
    print(f"| {args.flights} x {args.resolution}, {args.seconds:g} s | {w1:.1f} ({c1:.1f}) | {w2:.1f} ({c2:.1f}) | "
          f"{w1 / w2:.2f}x | {w1 / (c2 / 2):.2f}x | {'identical' if same else 'DIFFERENT'} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--work", type=Path, default=Path("/tmp/dtdata-bench-build"))
    sub = ap.add_subparsers(dest="part", required=True)
    d = sub.add_parser("decode")
    d.add_argument("--resolution", default="3840x2160")
    d.add_argument("--seconds", type=float, default=10)
    d.add_argument("--repeat", type=int, default=3, help="alternating decode/build rounds (medians)")
    d.add_argument("--detector", default="motion", help="detector name of the flight (motion or learned)")
    m = sub.add_parser("memory")
    m.add_argument("--resolution", default="1280x720")
    m.add_argument("--seconds", dest="seconds_list", type=float, nargs="+", default=[30, 120])
    m.add_argument("--altitude", type=float, default=50, help="30 m at 1280x720 runs the detector at scale 0.625")
    j = sub.add_parser("jobs")
    j.add_argument("--flights", type=int, default=4)
    j.add_argument("--resolution", default="1280x720")
    j.add_argument("--seconds", type=float, default=4)
    j.add_argument("--repeat", type=int, default=1, help="alternating --jobs 1 / --jobs 2 rounds (medians)")
    args = ap.parse_args()
    args.work.mkdir(parents=True, exist_ok=True)
    {"decode": decode, "memory": memory, "jobs": jobs}[args.part](args)


if __name__ == "__main__":
    main()
