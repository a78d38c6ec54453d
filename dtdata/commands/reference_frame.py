"""`dtdata reference-frame`: write a flight's reference frame to read GCP pixels from."""

from __future__ import annotations

from pathlib import Path

import click

from dtdata.commands._common import handle_errors


@click.command("reference-frame")
@click.argument("recipe", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--flight", "flight_id", required=True, help="Id of the flight.")
@click.option("--out", "out", required=True, type=click.Path(dir_okay=False, path_type=Path), help="Image file to write (.png, .jpg).")
@click.option("--grid", type=click.IntRange(min=10), default=None, help="Draw a labelled pixel grid every GRID pixels.")
@click.pass_context
@handle_errors
def reference_frame(ctx: click.Context, recipe: Path, flight_id: str, out: Path, grid: int | None) -> None:
    """Write the reference frame of a flight of RECIPE as an image.

    GCP pixel coordinates and the ROI are given in this frame's pixels; open
    the image in any viewer that shows the cursor position (or use --grid)
    to read them.
    """
    from dtdata.building.output import check_parents
    from dtdata.pipeline import reference_image, resolve_flight
    from dtdata.video.reference import write_reference_image

    check_parents(out, "image")
    flight, video, _ = resolve_flight(recipe, flight_id)
    write_reference_image(out, reference_image(flight, video), grid)
    if not ctx.obj["quiet"]:
        click.echo(f"{out}: reference frame {flight.reference_frame} of {flight.id}")
