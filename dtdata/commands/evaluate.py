"""`dtdata evaluate`: compare a build with ground truth."""

from __future__ import annotations

import json
from pathlib import Path

import click

from dtdata.commands._common import handle_errors


@click.group()
def evaluate() -> None:
    """Compare a build with ground truth."""


@evaluate.command("kinematics")
@click.argument("recording", type=click.Path(exists=True, file_okay=False, path_type=Path))
@click.option("--truth", type=click.Path(exists=True, dir_okay=False, path_type=Path), help="truth.parquet from `dtdata synth`; default: the one the manifest names.")
@click.option("--max-distance", type=click.FloatRange(min=0, min_open=True), default=2.0, show_default=True, help="Largest ground distance (m) at which a row matches a true vehicle.")
@click.option("--json", "json_out", type=click.Path(dir_okay=False, path_type=Path), help="Also write the metrics as JSON.")
@handle_errors
def evaluate_kinematics(recording: Path, truth: Path | None, max_distance: float, json_out: Path | None) -> None:
    """Position, speed and heading errors of RECORDING against exact truth."""
    from dtdata.evaluate import evaluate_kinematics as run

    result = run(recording, truth, max_distance_m=max_distance)
    if json_out is not None:
        json_out.write_text(json.dumps(result, indent=2) + "\n")
    width = max(len(k) for k in result)
    for k, v in result.items():
        click.echo(f"{k:<{width}}  {v:.4f}" if isinstance(v, float) else f"{k:<{width}}  {v}")


def _format_tracks_table(results: dict[str, dict]) -> list[str]:
    from dtdata.track.evaluation import METRICS

    names = list(results)
    short = [n if len(n) <= 28 else "..." + n[-25:] for n in names]
    width = max(len(m) for m in METRICS)
    cols = [max(10, len(s)) for s in short]
    lines = [f"{'metric':<{width}}  " + "  ".join(f"{s:>{c}}" for s, c in zip(short, cols, strict=True))]
    for m in METRICS:
        cells = []
        for n, c in zip(names, cols, strict=True):
            v = results[n][m]
            cells.append(f"{v:>{c}.4f}" if isinstance(v, float) else f"{v:>{c}}")
        lines.append(f"{m:<{width}}  " + "  ".join(cells))
    for n in names:
        sw = results[n]["id_switch_frames"]
        if sw and n != "overall":
            shown = ", ".join(f"{s['frame']} (gt {s['gt_id']} -> {s['pred_id']})" for s in sw[:20])
            more = f" and {len(sw) - 20} more" if len(sw) > 20 else ""
            lines.append(f"id switches in {n} at frames (0-based): {shown}{more}")
    return lines


@evaluate.command("tracks")
@click.option("--gt", "gt", multiple=True, required=True, type=click.Path(exists=True, path_type=Path), help="Ground truth: MOTChallenge .txt, CVAT .xml (video 1.1) or .zip (MOT 1.1), truth.parquet/tracks.parquet or a recording folder. Repeat with --pred for several sequences.")
@click.option("--pred", "pred", multiple=True, required=True, type=click.Path(exists=True, path_type=Path), help="Predicted tracks, in any of the same formats (a dtdata recording folder, typically).")
@click.option("--space", type=click.Choice(["image", "ground"]), default="image", show_default=True, help="image: IoU of pixel boxes; ground: distance of ground positions in metres.")
@click.option("--threshold", type=click.FloatRange(min=0, min_open=True), default=None, help="Match gate: smallest IoU (image, default 0.5) or largest distance in m (ground, default 1.0).")
@click.option("--min-visibility", type=click.FloatRange(0, 1), default=0.0, show_default=True, help="Ground truth less visible than this (truth.parquet / MOT16 visibility) is ignored, with the predictions on it.")
@click.option("--num-frames", type=click.IntRange(min=1), default=None, help="Frames in the recording; rows past it are an error (default: what the files say).")
@click.option("--json", "json_out", type=click.Path(dir_okay=False, path_type=Path), help="Also write the metrics as JSON (keys: hota, mota, idf1, ...).")
@handle_errors
def evaluate_tracks(
    gt: tuple[Path, ...],
    pred: tuple[Path, ...],
    space: str,
    threshold: float | None,
    min_visibility: float,
    num_frames: int | None,
    json_out: Path | None,
) -> None:
    """MOTA, MOTP, IDF1, HOTA and friends of predicted tracks against ground truth.

    Frames are matched by number: MOTChallenge files count from 1, CVAT and
    dtdata tables from 0, and dtdata converts each to 0-based frames.
    """
    from dtdata.errors import UsageError
    from dtdata.output import write_json_atomic
    from dtdata.track.evaluation import evaluate_many
    from dtdata.track.readers import read_tracks

    if len(gt) != len(pred):
        raise UsageError(f"--gt given {len(gt)} times and --pred {len(pred)} times; expected one --gt per --pred")
    pairs = [(read_tracks(g, "gt", num_frames), read_tracks(p, "pred", num_frames)) for g, p in zip(gt, pred, strict=True)]
    results = evaluate_many(pairs, space=space, threshold=threshold, min_visibility=min_visibility)
    if json_out is not None:
        data = next(iter(results.values())) if len(results) == 1 else results
        write_json_atomic(json_out, data)
    for line in _format_tracks_table(results):
        click.echo(line)
