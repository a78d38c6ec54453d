"""`dtdata report`: one HTML page for a build."""

from __future__ import annotations

from pathlib import Path

import click

from dtdata.commands._common import ProgressPrinter, handle_errors


@click.command()
@click.argument("build", type=click.Path(exists=True, file_okay=False, path_type=Path))
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=None, help="Folder for report.html and its pictures (report_files/); default: BUILD.")
@click.option("--clips", "clip_seconds", type=click.FloatRange(min=0), default=0.0, show_default=True, help="Seconds of annotated video to embed per recording (H.264, at most 960 px wide); 0 for none.")
@click.pass_context
@handle_errors
def report(ctx: click.Context, build: Path, out: Path | None, clip_seconds: float) -> None:
    """Write BUILD/report.html: recordings, vehicle counts by class, flags,
    schema checks, calibration quality, accuracy where ground truth exists,
    an annotated frame (and with --clips, a short annotated video) and the
    standard figures of every recording.

    A missing table, a moved video or an empty recording is marked on the
    page instead of stopping it.
    """
    from dtdata.building.output import check_parents
    from dtdata.render.report import write_report

    if out is not None:
        check_parents(out, "report")
    quiet = ctx.obj["quiet"]
    printer = ProgressPrinter(not quiet, unit="recordings")
    path = write_report(
        build, out, progress=lambda d, t: printer(build.name, "report", d, t), clip_seconds=clip_seconds
    )
    if not quiet:
        click.echo(f"{path}")
