"""`dtdata render`: draw a recording's tracks on its video."""

from __future__ import annotations

from pathlib import Path

import click

from dtdata.commands._common import ProgressPrinter, handle_errors


@click.command()
@click.argument("recording", type=click.Path(exists=True, file_okay=False, path_type=Path))
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), required=True, help="The file to write: NAME.mp4 for the annotated video (H.264, plays in a browser), or NAME.png for one frame (the first of the window); other suffixes are refused.")
@click.option("--start", type=click.FloatRange(min=0), default=None, help="First second to draw (recording time); default: the start.")
@click.option("--end", type=click.FloatRange(min=0), default=None, help="Second to stop at (recording time); default: the end.")
@click.option("--scale", type=click.FloatRange(0.1, 1.0), default=None, help="Output size relative to the video; 1 is full size (a 4K render then runs at a fifth to a quarter of decoding speed). Default: the video's size, at most --max-width wide.")
@click.option("--max-width", type=click.IntRange(min=1), default=None, help="Largest output width in pixels, keeping the aspect ratio (applied after --scale). Default: 1920 when --scale is not given, so a 4K video gives 1920x1080, rendered at about half of decoding speed; none when it is.")
@click.option("--layers", default="boxes,ids,speed,trails,lanes,gcps", show_default=True, help="Comma-separated layers: boxes (oriented footprints), bbox (the table's axis-aligned boxes), ids (id and class), speed (km/h), trails, lanes, gcps; or 'all'.")
@click.option("--video", type=click.Path(dir_okay=False, path_type=Path), default=None, help="The source video, if it has moved since the build; default: the one manifest.json names. It must have the size, frame rate and frame count the build recorded.")
@click.option("--trail", "trail_seconds", type=click.FloatRange(0, 30), default=1.5, show_default=True, help="Length of the trails in seconds.")
@click.option("--crf", type=click.IntRange(0, 51), default=23, show_default=True, help="x264 quality: lower is better and bigger.")
@click.option("--preset", type=click.Choice(["ultrafast", "superfast", "veryfast", "faster", "fast", "medium"]), default="ultrafast", show_default=True, help="x264 speed preset; slower presets give smaller files.")
@click.pass_context
@handle_errors
def render(
    ctx: click.Context,
    recording: Path,
    out: Path,
    start: float | None,
    end: float | None,
    scale: float | None,
    max_width: int | None,
    layers: str,
    video: Path | None,
    trail_seconds: float,
    crf: int,
    preset: str,
) -> None:
    """Draw RECORDING's vehicles on its video and write OUT as H.264 (.mp4), or one frame as a picture (.png).

    Oriented boxes, track id and class, current speed in km/h, trails,
    lane centre lines (when the build has lanes) and GCPs with their
    residuals, mapped into each frame through its registration. The video
    is streamed; the file appears only when complete.

    By default the output is at most 1920 pixels wide (a 4K flight gives
    1920x1080); --scale 1 keeps the full size, --max-width sets another limit.
    """
    from dtdata.render.video import parse_layers, render_video

    quiet = ctx.obj["quiet"]
    printer = ProgressPrinter(not quiet)
    result = render_video(
        recording,
        out,
        start=start,
        end=end,
        scale=scale,
        max_width=max_width,
        layers=parse_layers(layers),
        video=video,
        trail_seconds=trail_seconds,
        crf=crf,
        preset=preset,
        progress=lambda d, t: printer(recording.name, "render", d, t),
    )
    if not quiet:
        click.echo(
            f"{result.path}: {result.frames} frames, {result.width}x{result.height}, "
            f"{result.fps:.1f} frames/s"
        )
