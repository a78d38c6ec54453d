"""Make the pictures under docs/img/ from the demo build, as the tool draws them now.

Run from anywhere, with the environment dtdata is installed in:

    .venv/bin/python docs/make_images.py              # builds the demo in a temporary folder
    .venv/bin/python docs/make_images.py --build build/docs-demo   # or keeps the build there

It builds recipes/demo.yaml, then writes

- docs/img/demo01_frame.png: the frame the README's render command draws
  (``dtdata render build/demo/demo01 --out ... --start 2.2 --scale 0.6``);
- docs/img/demo01_speed.png: ``dtdata plot``'s speed distribution of demo01.

Only the `dtdata` command is used (through its entry point, dtdata.cli:main),
so the pictures are exactly what a user of the README gets.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
IMG = REPO / "docs" / "img"
RECIPE = REPO / "recipes" / "demo.yaml"
RECORDING = "demo01"
# The README's render command: `--start 2.2 --scale 0.6`.
FRAME_OPTIONS = ["--start", "2.2", "--scale", "0.6"]
# Figures of `dtdata plot` copied into docs/img/, by file name.
PLOTS = [f"{RECORDING}_speed.png"]


def dtdata(*args: str) -> None:
    """Run ``dtdata ARGS`` in this Python; stop on failure."""
    command = [sys.executable, "-c", "from dtdata.cli import main; main()", *args]
    print("dtdata", " ".join(args), flush=True)
    subprocess.run(command, cwd=REPO, check=True)


def make_images(build: Path) -> list[Path]:
    """Build the demo into ``build`` and write the docs' pictures; return their paths."""
    dtdata("build", str(RECIPE), "--out", str(build))
    IMG.mkdir(parents=True, exist_ok=True)
    frame = IMG / f"{RECORDING}_frame.png"
    dtdata("render", str(build / RECORDING), "--out", str(frame), *FRAME_OPTIONS)
    plots = build / "plots"
    dtdata("plot", str(build), "--out", str(plots))
    written = [frame]
    for name in PLOTS:
        shutil.copyfile(plots / name, IMG / name)
        written.append(IMG / name)
    return written


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--build",
        type=Path,
        help="folder for the demo build (kept, and reused when up to date); "
        "default: a temporary folder, removed afterwards",
    )
    options = parser.parse_args(argv)
    if options.build is not None:
        written = make_images(options.build.resolve())
    else:
        with tempfile.TemporaryDirectory(prefix="dtdata-docs-img-") as tmp:
            written = make_images(Path(tmp) / "demo")
    for path in written:
        print("wrote", path.relative_to(REPO))
    return 0


if __name__ == "__main__":
    sys.exit(main())
