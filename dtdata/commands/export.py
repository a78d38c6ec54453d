"""`dtdata export`: write a build in highD, inD, NGSIM, MOTChallenge or plain CSV layout."""

from __future__ import annotations

from pathlib import Path

import click

from dtdata.commands._common import handle_errors
from dtdata.registry import PLUGINS

#: The registered exporters, in registry order (highd, ind, ngsim, mot, csv).
FORMATS = tuple(PLUGINS["exporter"])


@click.command()
@click.argument("build", type=click.Path(exists=True, file_okay=False, path_type=Path))
@click.option("--to", "fmt", type=click.Choice(FORMATS), required=True, help="Format to write (see docs/exports.md).")
@click.option(
    "--dest",
    type=click.Path(path_type=Path),
    required=True,
    help="Destination folder; must be empty, absent or an earlier dtdata export (replaced as a whole).",
)
@click.pass_context
@handle_errors
def export(ctx: click.Context, build: Path, fmt: str, dest: Path) -> None:
    """Export the recordings of BUILD to another format.

    BUILD is a build folder or one recording folder.

    highd: NN_tracks.csv, NN_tracksMeta.csv, NN_recordingMeta.csv per
    recording. ind: the same three tables in inD's columns. ngsim: one
    trajectories CSV, feet, 10 Hz. mot: one MOTChallenge txt per recording,
    boxes in reference pixels. csv: dtdata's own tables as CSV. The folder
    is written in a staging folder and moved into place when complete.
    """
    from dtdata.formats._common import export_build

    files = export_build(build, fmt, dest)
    if not ctx.obj["quiet"]:
        click.echo(f"wrote {len(files)} file(s) to {dest}")
        for f in files:
            click.echo(f"  {f.name}")
