"""`dtdata synth`: render a synthetic flight with exact ground truth."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

from dtdata.commands._common import ProgressPrinter, handle_errors

#: SynthSpec field -> the option that sets it, for messages in the user's terms.
OPTIONS = {"lanes_per_direction": "--lanes", "gcp_noise_px": "--gcp-noise", "red_light": "--red-light"}


@click.command()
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
@click.option("--red-light", type=(float, float), default=None, metavar="START END", help="Seconds of the clip during which a traffic light mid-view is red for +x traffic (stop-and-go).")
@click.option("--road", type=click.Choice(["straight", "curved"]), default="straight", show_default=True, help="A straight road along x, or one that turns left (towards +y) on a circle of --radius.")
@click.option("--radius", type=float, default=None, metavar="R", help="Radius of the curved road's centre line in metres, 100 to 3000 (with --road curved).")
@click.option("--orthophoto", "orthophoto", type=click.FloatRange(0.01, 2.0), default=None, metavar="M_PER_PX", help="Also write OUT/orthophoto.tif: a GeoTIFF of the empty ground at this pixel size (m), lit as at another time of day.")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), required=True, help="Folder for video.mp4, truth.parquet, gt.txt, recipe.yaml; it must not hold such files unless synth wrote them.")
@click.pass_context
@handle_errors
def synth(ctx: click.Context, resolution: str, out: Path, orthophoto: float | None, **options: Any) -> None:
    """Render a synthetic drone flight with exact ground truth.

    Writes OUT/video.mp4 (H.264), OUT/truth.parquet (per frame and vehicle,
    ground frame), OUT/gt.txt (MOTChallenge boxes) and OUT/recipe.yaml, a
    recipe that builds the flight with `dtdata build OUT/recipe.yaml`.
    """
    from dtdata.errors import UsageError
    from dtdata.synth import SynthSpec, render_flight
    from dtdata.synth.spec import MAX_RESOLUTION, MIN_SIDE_PX, RADIUS_RANGE, SpecError

    try:
        w, h = (int(x) for x in resolution.lower().split("x"))
    except ValueError:
        raise UsageError(f"--resolution: expected WIDTHxHEIGHT such as 1280x720, got {resolution!r}") from None
    try:
        spec = SynthSpec(resolution=(w, h), **options)
    except SpecError as exc:
        option = OPTIONS.get(exc.field, "--" + exc.field.replace("_", "-"))
        reason = exc.reason
        if exc.field == "resolution":
            lo, (mw, mh) = MIN_SIDE_PX, MAX_RESOLUTION
            reason = f"expected WIDTHxHEIGHT, even numbers from {lo} up to {mw}x{mh}, got {resolution}"
        elif exc.field == "red_light":
            start, end = options["red_light"]
            reason = f"expected START END seconds with START before END, got {start:g} {end:g}"
        elif exc.field == "radius":
            lo, hi = RADIUS_RANGE
            if options["radius"] is None:
                reason = f"required with --road curved: the radius in metres, {lo:g} to {hi:g}"
            elif options["road"] == "straight":
                reason = f"only with --road curved, got --radius {options['radius']:g} for a straight road"
            else:
                reason = f"expected metres from {lo:g} to {hi:g}, got {options['radius']:g}"
        raise UsageError(f"{option}: {reason}") from None
    quiet = ctx.obj["quiet"]
    printer = ProgressPrinter(not quiet)
    res = render_flight(
        spec, out, progress=lambda d, t: printer("synth", "render", d, t), orthophoto_m_per_px=orthophoto
    )
    if not quiet:
        click.echo(f"{res.video}: {res.num_frames} frames at {res.fps:g} fps, {res.resolution[0]}x{res.resolution[1]}")
        click.echo(f"{res.recipe}: build it with `dtdata build {res.recipe}`")
        if orthophoto is not None:
            click.echo(f"{out / 'orthophoto.tif'}: the empty ground at {orthophoto:g} m a pixel, in the scene's metres")
