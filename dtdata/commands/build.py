"""`dtdata build`: run a recipe."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import click

from dtdata.commands._common import ProgressPrinter, handle_errors


@click.command()
@click.argument("recipe", type=click.Path(dir_okay=False, path_type=Path))
@click.option(
    "--out",
    type=click.Path(file_okay=False, path_type=Path),
    help="Output folder; overrides the recipe's dataset.output.",
)
@click.option(
    "--jobs",
    "-j",
    type=click.IntRange(min=1),
    default=None,
    help="Flights built at once; default: one per core, at most one per flight.",
)
@click.option(
    "--executor",
    type=click.Choice(["local", "ray"]),
    default="local",
    show_default=True,
    help="Where flights run: this machine's processes, or a Ray cluster (pip install 'dtdata[ray]').",
)
@click.option("--address", default=None, help="Ray cluster address (with --executor ray); default: a local Ray.")
@click.option("--force", is_flag=True, help="Rebuild every flight, even those that are up to date.")
@click.pass_context
@handle_errors
def build(
    ctx: click.Context,
    recipe: Path,
    out: Path | None,
    jobs: int | None,
    executor: str,
    address: str | None,
    force: bool,
) -> None:
    """Build the dataset that RECIPE describes.

    Writes one folder per flight, OUT/<flight id>/, with tracks.parquet,
    tracksMeta.parquet, recordingMeta.parquet, frames.parquet,
    calibration.json, calibration.png and manifest.json. Each
    recording is written to a temporary folder and moved into place only
    when complete. Flights whose recording is up to date (nothing that
    decides its tables changed) are skipped; an interrupted build resumes
    with the flights that had not finished.

    Ctrl-C or SIGTERM stops the build cleanly: flights still running are
    stopped (their temporary folders removed), finished recordings stay;
    exit code 130 (Ctrl-C) or 143 (SIGTERM). A second build into a folder
    that a running build is writing is refused, naming that build's pid.
    """
    from dtdata.building.executor import Interrupted, signals_as_interrupts
    from dtdata.pipeline import build as run_build

    quiet = ctx.obj["quiet"]
    if address and executor != "ray":
        raise click.UsageError("--address needs --executor ray")
    try:
        with signals_as_interrupts():
            result = run_build(
                recipe,
                out=out,
                progress=ProgressPrinter(not quiet),
                jobs=jobs,
                executor=executor,
                address=address,
                force=force,
            )
    except KeyboardInterrupt as exc:
        stop = exc if isinstance(exc, Interrupted) else Interrupted()
        if not quiet and sys.stderr.isatty():
            click.echo("", err=True)  # end a progress bar drawn in place
        click.echo(_interrupted_message(stop), err=True)
        sys.exit(stop.exit_code)
    if not quiet:
        for r in result.recordings:
            state = "up to date, skipped" if r.skipped else "built"
            if r.reused:
                state += f"; {', '.join(r.reused)} reused from the cache"
            click.echo(f"{r.folder}: {r.num_tracks} tracks, {r.num_frames} frames ({state})")


def _interrupted_message(stop: Any) -> str:
    """``Interrupted (SIGTERM): ...``: what is kept and how to go on."""
    where = f" in {stop.folder}" if stop.folder is not None else ""
    kept = f"finished and kept{where}: {', '.join(stop.finished)}" if stop.finished else f"no recording finished{where}"
    rest = f"; not built: {', '.join(stop.pending)}" if stop.pending else ""
    return (
        f"Interrupted ({stop.signal_name}): {kept}{rest}. "
        "Run the same command again to build the rest (finished recordings are skipped)"
    )
