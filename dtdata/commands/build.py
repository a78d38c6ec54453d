"""`dtdata build`: run a recipe."""

from __future__ import annotations

from pathlib import Path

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
    """
    from dtdata.pipeline import build as run_build

    quiet = ctx.obj["quiet"]
    if address and executor != "ray":
        raise click.UsageError("--address needs --executor ray")
    result = run_build(
        recipe,
        out=out,
        progress=ProgressPrinter(not quiet),
        jobs=jobs,
        executor=executor,
        address=address,
        force=force,
    )
    if not quiet:
        for r in result.recordings:
            state = "up to date, skipped" if r.skipped else "built"
            if r.reused:
                state += f"; {', '.join(r.reused)} reused from the cache"
            click.echo(f"{r.folder}: {r.num_tracks} tracks, {r.num_frames} frames ({state})")
