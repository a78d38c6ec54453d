"""`dtdata plot`: the standard figures of a build."""

from __future__ import annotations

from pathlib import Path

import click

from dtdata.commands._common import ProgressPrinter, handle_errors


@click.command()
@click.argument("build", type=click.Path(exists=True, file_okay=False, path_type=Path))
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=None, help="Folder for the PNG files; default: BUILD/plots.")
@click.pass_context
@handle_errors
def plot(ctx: click.Context, build: Path, out: Path | None) -> None:
    """Draw the standard figures of BUILD as PNG files.

    Per recording: speed distribution with its mean, position heatmap,
    mean speed by lane, mean speed per frame, vehicles per class, track
    lengths, GCP residuals and registration quality over time. Per dataset:
    speed per recording (box plots) and the mean speed per frame of the
    recordings on one axis. A figure whose data is absent (no lanes, no
    manifest) is listed as skipped, with the reason.
    """
    from dtdata.building.output import check_parents
    from dtdata.render.plots import plot_build

    if out is not None:
        check_parents(out, "plots")
    quiet = ctx.obj["quiet"]
    printer = ProgressPrinter(not quiet, unit="recordings")
    plots = plot_build(build, out, progress=lambda d, t: printer(build.name, "plot", d, t))
    if quiet:
        return
    for p in plots:
        where = p.recording or "dataset"
        if p.path is not None:
            click.echo(f"{p.path}")
        else:
            click.echo(f"skipped {where} {p.name}: {p.note}")
