"""SHA-256 of the tables of four reference builds, to show that a code move changed no output.

The four flights cover the main paths of a build: the demo (top-down, synthetic
GCPs), an oblique flight, latitude/longitude GCPs with a lens model, and
declared lanes. Run it before and after a change and compare the lines:

    python benchmarks/table_digests.py --out /tmp/digests   # prints one line per table

The rendered videos are kept under OUT/videos and reused by later runs (H.264
encoding with several threads is not bit-exact from run to run), so two runs
with the same OUT compare the builds alone. Tables are compared byte for
byte; `manifest.json` is not (it holds timings).
"""

from __future__ import annotations

import argparse
import hashlib
import pickle
import shutil
from pathlib import Path

import numpy as np
import yaml

import dtdata
from dtdata.synth import SynthResult, SynthSpec, render_flight

ROOT = Path(__file__).resolve().parent.parent
TABLES = ("tracks", "tracksMeta", "recordingMeta", "frames")
LAT0, LON0 = 36.35, 127.38


def _recipe(folder: Path, name: str, flights: list[dict]) -> Path:
    path = folder / f"{name}.yaml"
    path.write_text(yaml.safe_dump({"dataset": {"name": name, "output": str(folder / name)}, "flights": flights}))
    return path


def _render(spec: SynthSpec, folder: Path) -> SynthResult:
    """Render a flight into `folder`, or reuse the one rendered there before."""
    stamp = folder / "spec.txt"
    if stamp.is_file() and stamp.read_text() == repr(spec):
        return pickle.loads((folder / "result.pkl").read_bytes())
    res = render_flight(spec, folder)
    (folder / "result.pkl").write_bytes(pickle.dumps(res))
    stamp.write_text(repr(spec))
    return res


def _flight(flight_id: str, res: SynthResult, view: str, altitude: float) -> dict:
    gcps = [{"pixel": [float(v) for v in p], "world": [float(v) for v in w]} for p, w in res.gcps]
    return {"id": flight_id, "video": str(res.video), "truth": str(res.truth), "altitude": altitude,
            "view": view, "gcps": gcps}


def recipes(work: Path, videos: Path) -> list[Path]:
    """Write the four reference recipes under `work` (rendering the videos they need under `videos`)."""
    from dtdata.geometry.gcps import GeoFrame

    demo = yaml.safe_load((ROOT / "recipes" / "demo.yaml").read_text())
    demo["dataset"]["output"] = str(work / "demo")
    (work / "demo.yaml").write_text(yaml.safe_dump(demo))
    out = [work / "demo.yaml"]
    spec = SynthSpec(altitude=50, view="oblique", seconds=3.0, resolution=(960, 540), seed=2)
    out.append(_recipe(work, "oblique", [_flight("ob1", _render(spec, videos / "oblique"), "oblique", 50)]))
    res = _render(SynthSpec(seconds=3.0, resolution=(960, 540), seed=8), videos / "geo")
    lat, lon = GeoFrame(LAT0, LON0).to_geo(np.array([w for _, w in res.gcps]))
    K = res.camera.K
    camera = {"fx": float(K[0, 0]), "fy": float(K[1, 1]), "cx": float(K[0, 2]), "cy": float(K[1, 2]),
              "distortion": [0.0, 0.0, 0.0, 0.0, 0.0]}
    gcps = [{"pixel": [float(v) for v in p], "lat": float(a), "lon": float(o)}
            for (p, _), a, o in zip(res.gcps, lat, lon, strict=True)]
    out.append(_recipe(work, "geo", [{"id": "g1", "video": str(res.video), "altitude": 50, "view": "top-down",
                                       "gcps": gcps, "camera": camera}]))
    lanes = {"space": "ground", "centerlines": [
        {"id": i + 1, "points": [[-80, y], [80, y]] if y < 0 else [[80, y], [-80, y]], "width": 3.5}
        for i, y in enumerate((-10.25, -6.75, -3.25, 3.25, 6.75, 10.25))]}
    spec = SynthSpec(altitude=40, seconds=3.0, fps=25.0, resolution=(960, 540), seed=5)
    out.append(_recipe(work, "lanes", [{**_flight("ln1", _render(spec, videos / "lanes"), "top-down", 40), "lanes": lanes}]))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True, help="work folder (emptied first, but for OUT/videos)")
    args = parser.parse_args()
    work = args.out / "builds"
    shutil.rmtree(work, ignore_errors=True)
    work.mkdir(parents=True)
    for recipe in recipes(work, args.out / "videos"):
        result = dtdata.build(recipe)
        for rec in result.recordings:
            for table in TABLES:
                path = rec.folder / f"{table}.parquet"
                print(f"{recipe.stem}/{rec.folder.name}/{table} {hashlib.sha256(path.read_bytes()).hexdigest()}")


if __name__ == "__main__":
    main()
