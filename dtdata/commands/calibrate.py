"""`dtdata calibrate`: the calibration report of one flight, without a build."""

from __future__ import annotations

import json
from pathlib import Path

import click

from dtdata.commands._common import check_output_file, handle_errors, write_output_file


@click.command()
@click.argument("recipe", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--flight", "flight_id", required=True, help="Id of the flight to calibrate.")
@click.option("--json", "json_out", type=click.Path(dir_okay=False, path_type=Path), help="Also write the report as JSON.")
@click.option("--png", "png_out", type=click.Path(dir_okay=False, path_type=Path), help="Also draw the reference frame with GCPs and residual arrows.")
@click.pass_context
@handle_errors
def calibrate(ctx: click.Context, recipe: Path, flight_id: str, json_out: Path | None, png_out: Path | None) -> None:
    """Print the GCP calibration report of one flight of RECIPE.

    Per GCP: residual and leave-one-out error in metres; then the share of
    the region of interest the GCPs span, the conditioning of the fit and
    warnings. Exits 1 when the GCPs cannot give a calibration.
    """
    from dtdata.building.output import check_parents
    from dtdata.geometry.report import calibrate_flight, report_text, write_report_png
    from dtdata.pipeline import reference_image, resolve_flight

    # Output paths are checked before any work.
    if json_out is not None:
        check_output_file(json_out, "--json")
    if png_out is not None:
        check_parents(png_out, "picture")
    flight, video, info = resolve_flight(recipe, flight_id)
    cal, rep = calibrate_flight(flight, (info.width, info.height))
    click.echo(report_text(rep))
    if json_out is not None:
        write_output_file(json_out, json.dumps(rep, indent=2) + "\n", "--json")
    if png_out is not None:
        write_report_png(png_out, reference_image(flight, video), rep, cal, flight.roi)
