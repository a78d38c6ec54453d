"""The ``dtdata`` command line: a thin layer over the library.

Each command parses its options, calls the library and prints the result.
Errors raised by dtdata become a one-line message on stderr and an exit
code: 2 for recipe and usage errors, 1 for data errors.
"""

from __future__ import annotations

import functools
import json
import logging
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import click

from dtdata import __version__
from dtdata.errors import DtdataError

log = logging.getLogger("dtdata")


def _handle_errors(fn: Callable[..., Any]) -> Callable[..., Any]:
    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except DtdataError as exc:
            message = str(exc).splitlines()
            click.echo(f"Error: {message[0]}", err=True)
            for line in message[1:]:
                click.echo(f"  {line}", err=True)
            sys.exit(exc.exit_code)

    return wrapper


class _ProgressPrinter:
    """Prints ``flight stage done/total fps`` lines to stderr, throttled."""

    def __init__(self, enabled: bool) -> None:
        self.enabled = enabled
        self._last = 0.0
        self._start: dict[tuple[str, str], float] = {}
        self._tty = sys.stderr.isatty()

    def __call__(self, flight: str, stage: str, done: int, total: int) -> None:
        if not self.enabled:
            return
        key = (flight, stage)
        now = time.perf_counter()
        t0 = self._start.setdefault(key, now)
        finished = total and done >= total
        if not finished and now - self._last < (0.2 if self._tty else 5.0):
            return
        self._last = now
        rate = done / (now - t0) if now > t0 else 0.0
        of = f"/{total}" if total else ""
        line = f"{flight}: {stage} {done}{of} frames, {rate:.1f} frames/s"
        if self._tty:
            click.echo(f"\r{line:<72}", err=True, nl=bool(finished))
        elif finished:
            click.echo(line, err=True)


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="dtdata")
@click.option("-v", "--verbose", count=True, help="More log output (repeat for debug).")
@click.option("-q", "--quiet", is_flag=True, help="Only errors; no progress.")
@click.pass_context
def main(ctx: click.Context, verbose: int, quiet: bool) -> None:
    """dtdata: vehicle trajectory datasets from hovering-drone traffic video.

    Write a recipe (see docs/recipe.md), run `dtdata build recipe.yaml`, and
    load the per-recording Parquet tables with pandas or `dtdata.load()`.
    """
    level = logging.ERROR if quiet else [logging.WARNING, logging.INFO, logging.DEBUG][min(verbose, 2)]
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")
    ctx.obj = {"quiet": quiet}


@main.command()
@click.argument("recipe", type=click.Path(dir_okay=False, path_type=Path))
@click.option(
    "--out",
    type=click.Path(file_okay=False, path_type=Path),
    help="Output folder; overrides the recipe's dataset.output.",
)
@click.pass_context
@_handle_errors
def build(ctx: click.Context, recipe: Path, out: Path | None) -> None:
    """Build the dataset that RECIPE describes.

    Writes one folder per flight, OUT/<flight id>/, with tracks.parquet,
    tracksMeta.parquet, recordingMeta.parquet and manifest.json. Each
    recording is written to a temporary folder and moved into place only
    when complete.
    """
    from dtdata.pipeline import build as run_build

    quiet = ctx.obj["quiet"]
    result = run_build(recipe, out=out, progress=_ProgressPrinter(not quiet))
    if not quiet:
        for r in result.recordings:
            click.echo(f"{r.folder}: {r.num_tracks} tracks, {r.num_frames} frames")


@main.command()
@click.option("--altitude", type=click.FloatRange(30, 80), default=50.0, show_default=True, help="Camera height above the road in metres.")
@click.option("--view", type=click.Choice(["top-down", "oblique"]), default="top-down", show_default=True, help="Straight down, or tilted (50 degrees below the horizon unless --pitch).")
@click.option("--pitch", type=click.FloatRange(40, 90), default=None, help="Degrees below the horizon (90 = straight down).")
@click.option("--seconds", type=click.FloatRange(min=0, min_open=True), default=10.0, show_default=True, help="Length of the clip.")
@click.option("--fps", type=click.FloatRange(min=1, max=120), default=30.0, show_default=True, help="Frame rate.")
@click.option("--resolution", default="1280x720", show_default=True, help="WIDTHxHEIGHT, even numbers, up to 3840x2160.")
@click.option("--density", type=click.Choice(["light", "moderate", "dense"]), default="moderate", show_default=True, help="Traffic density.")
@click.option("--lanes", "lanes_per_direction", type=click.IntRange(2, 4), default=3, show_default=True, help="Lanes per direction.")
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True, help="Random seed; the same seed gives the same flight.")
@click.option("--jitter", type=click.FloatRange(0, 10), default=1.0, show_default=True, help="Scale of camera jitter and drift (0 = still camera).")
@click.option("--noise", type=click.FloatRange(0, 50), default=2.0, show_default=True, help="Sensor noise, grey levels (std dev).")
@click.option("--gcp-noise", "gcp_noise_px", type=click.FloatRange(0, 20), default=0.0, show_default=True, help="Noise on GCP pixels (std dev, px).")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), required=True, help="Folder for video.mp4, truth.parquet, gt.txt, recipe.yaml.")
@click.pass_context
@_handle_errors
def synth(ctx: click.Context, resolution: str, out: Path, **options: Any) -> None:
    """Render a synthetic drone flight with exact ground truth.

    Writes OUT/video.mp4 (H.264), OUT/truth.parquet (per frame and vehicle,
    ground frame), OUT/gt.txt (MOTChallenge boxes) and OUT/recipe.yaml, a
    recipe that builds the flight with `dtdata build OUT/recipe.yaml`.
    """
    from dtdata.errors import UsageError
    from dtdata.synth import SynthSpec, render_flight

    try:
        w, h = (int(x) for x in resolution.lower().split("x"))
    except ValueError:
        raise UsageError(f"--resolution: expected WIDTHxHEIGHT such as 1280x720, got {resolution!r}") from None
    try:
        spec = SynthSpec(resolution=(w, h), **options)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    quiet = ctx.obj["quiet"]
    printer = _ProgressPrinter(not quiet)
    res = render_flight(spec, out, progress=lambda d, t: printer("synth", "render", d, t))
    if not quiet:
        click.echo(f"{res.video}: {res.num_frames} frames at {res.fps:g} fps, {res.resolution[0]}x{res.resolution[1]}")
        click.echo(f"{res.recipe}: build it with `dtdata build {res.recipe}`")


@main.command()
@click.argument("path", type=click.Path(exists=True, path_type=Path))
@click.option("--json", "json_out", type=click.Path(dir_okay=False, path_type=Path), help="Also write the report as JSON.")
@click.option("--limit", type=click.IntRange(min=1), default=200, show_default=True, help="Most failures printed.")
@click.pass_context
@_handle_errors
def validate(ctx: click.Context, path: Path, json_out: Path | None, limit: int) -> None:
    """Check a recording or dataset folder against dtdata's schemas.

    Prints every failure (table, column, row, rule); exits 0 when all
    checks hold and 1 otherwise.
    """
    from dtdata.validation import validate_path

    report = validate_path(path)
    if json_out is not None:
        json_out.write_text(json.dumps(report.to_dict(), indent=2) + "\n")
    if not ctx.obj["quiet"] or not report.ok:
        click.echo(report.to_text(limit=limit))
    sys.exit(0 if report.ok else 1)


@main.group()
def evaluate() -> None:
    """Compare a build with ground truth."""


@evaluate.command("kinematics")
@click.argument("recording", type=click.Path(exists=True, file_okay=False, path_type=Path))
@click.option("--truth", type=click.Path(exists=True, dir_okay=False, path_type=Path), help="truth.parquet from `dtdata synth`; default: the one the manifest names.")
@click.option("--max-distance", type=click.FloatRange(min=0, min_open=True), default=2.0, show_default=True, help="Largest ground distance (m) at which a row matches a true vehicle.")
@click.option("--json", "json_out", type=click.Path(dir_okay=False, path_type=Path), help="Also write the metrics as JSON.")
@_handle_errors
def evaluate_kinematics(recording: Path, truth: Path | None, max_distance: float, json_out: Path | None) -> None:
    """Position, speed and heading errors of RECORDING against exact truth."""
    from dtdata.evaluate import evaluate_kinematics as run

    result = run(recording, truth, max_distance_m=max_distance)
    if json_out is not None:
        json_out.write_text(json.dumps(result, indent=2) + "\n")
    width = max(len(k) for k in result)
    for k, v in result.items():
        click.echo(f"{k:<{width}}  {v:.4f}" if isinstance(v, float) else f"{k:<{width}}  {v}")


if __name__ == "__main__":  # pragma: no cover
    main()
