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
@click.pass_context
@handle_errors
def build(ctx: click.Context, recipe: Path, out: Path | None) -> None:
    """Build the dataset that RECIPE describes.

    Writes one folder per flight, OUT/<flight id>/, with tracks.parquet,
    tracksMeta.parquet, recordingMeta.parquet, frames.parquet,
    calibration.json, calibration.png and manifest.json. Each
    recording is written to a temporary folder and moved into place only
    when complete.
    """
    from dtdata.pipeline import build as run_build

    quiet = ctx.obj["quiet"]
    result = run_build(recipe, out=out, progress=ProgressPrinter(not quiet))
    if not quiet:
        for r in result.recordings:
            click.echo(f"{r.folder}: {r.num_tracks} tracks, {r.num_frames} frames")
