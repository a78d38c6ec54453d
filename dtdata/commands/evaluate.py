"""`dtdata evaluate`: compare a build with ground truth."""

from __future__ import annotations

import json
from pathlib import Path

import click

from dtdata.commands._common import (
    SuggestingGroup,
    check_output_file,
    handle_errors,
    write_output_file,
)

#: The default of ``--min-track-seconds``: :data:`dtdata.evaluate.MIN_TRACK_SECONDS`, which
#: ``dtdata report`` uses too (kept here so that ``--help`` does not import pandas; a test
#: checks that the two agree).
MIN_TRACK_SECONDS = 2.0


@click.group(cls=SuggestingGroup)
def evaluate() -> None:
    """Compare a build with ground truth."""


@evaluate.command("kinematics")
@click.argument("recording", type=click.Path(exists=True, file_okay=False, path_type=Path))
@click.option("--truth", type=click.Path(exists=True, dir_okay=False, path_type=Path), help="truth.parquet from `dtdata synth`; default: the one the manifest names.")
@click.option("--max-distance", type=click.FloatRange(min=0, min_open=True), default=2.0, show_default=True, help="Largest ground distance (m) at which a row matches a true vehicle.")
@click.option("--min-track-seconds", type=click.FloatRange(min=0), default=MIN_TRACK_SECONDS, show_default=True, help="Error statistics over tracks at least this long (their span of whole boxes); found counts use every track. `dtdata report` uses the same default.")
@click.option("--json", "json_out", type=click.Path(dir_okay=False, path_type=Path), help="Also write the metrics as JSON.")
@handle_errors
def evaluate_kinematics(
    recording: Path, truth: Path | None, max_distance: float, min_track_seconds: float, json_out: Path | None
) -> None:
    """Errors of RECORDING against exact synthetic truth.

    Vehicles found; position, speed, acceleration and heading errors; lane
    and preceding-vehicle agreement. RECORDING is one recording folder of a
    build (BUILD/<flight id>), not the build folder.
    """
    from dtdata.evaluate import evaluate_kinematics as run

    if json_out is not None:
        check_output_file(json_out, "--json")
    result = run(recording, truth, max_distance_m=max_distance, min_track_seconds=min_track_seconds)
    if json_out is not None:
        write_output_file(json_out, json.dumps(result, indent=2) + "\n", "--json")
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
    from dtdata.track.evaluation import evaluate_many
    from dtdata.track.readers import read_tracks

    if len(gt) != len(pred):
        raise UsageError(f"--gt given {len(gt)} times and --pred {len(pred)} times; expected one --gt per --pred")
    if json_out is not None:
        check_output_file(json_out, "--json")
    pairs = [(read_tracks(g, "gt", num_frames), read_tracks(p, "pred", num_frames)) for g, p in zip(gt, pred, strict=True)]
    results = evaluate_many(pairs, space=space, threshold=threshold, min_visibility=min_visibility)
    if json_out is not None:
        data = next(iter(results.values())) if len(results) == 1 else results
        write_output_file(json_out, json.dumps(data, indent=2, default=str) + "\n", "--json")
    for line in _format_tracks_table(results):
        click.echo(line)
_BOX_FORMATS = ["mot", "visdrone", "yolo", "cvat-video", "cvat-mot"]


@evaluate.command("detections")
@click.argument("predictions", type=click.Path(exists=True, path_type=Path))
@click.option("--truth", "truth", type=click.Path(exists=True, path_type=Path), required=True, help="Ground truth: MOTChallenge gt.txt (e.g. from `dtdata synth`) or a folder of YOLO per-frame txt.")
@click.option("--format", "pred_format", type=click.Choice(_BOX_FORMATS), default="mot", show_default=True, help="Format of PREDICTIONS.")
@click.option("--truth-format", type=click.Choice(["mot", "yolo"]), default="mot", show_default=True, help="Format of --truth.")
@click.option("--frame-size", default=None, metavar="WxH", help="Frame size in pixels; needed for YOLO files (normalised boxes).")
@click.option("--names", default=None, metavar="NAME,...", help="Class names of numeric classes 0, 1, ... in YOLO files (and 1, 2, ... in MOT files).")
@click.option("--iou", type=click.FloatRange(0, 1, min_open=True), default=0.5, show_default=True, help="IoU for precision and recall.")
@click.option("--class-agnostic", is_flag=True, help="Match boxes regardless of class.")
@click.option("--json", "json_out", type=click.Path(dir_okay=False, path_type=Path), help="Also write the metrics as JSON.")
@handle_errors
def evaluate_detections(
    predictions: Path,
    truth: Path,
    pred_format: str,
    truth_format: str,
    frame_size: str | None,
    names: str | None,
    iou: float,
    class_agnostic: bool,
    json_out: Path | None,
) -> None:
    """Precision, recall and AP of PREDICTIONS against --truth, per class.

    Prints precision and recall at --iou, AP@0.5 and AP@0.5:0.95 (COCO,
    101 recall points) for every class and over all.
    """
    from dtdata.detect.metrics import evaluate_detections as run
    from dtdata.detect.metrics import frames_from_rows
    from dtdata.errors import UsageError
    from dtdata.formats.detections import read_boxes

    if json_out is not None:
        check_output_file(json_out, "--json")
    size = None
    if frame_size is not None:
        try:
            w, h = (int(x) for x in frame_size.lower().split("x"))
        except ValueError:
            raise UsageError(f"--frame-size: expected WIDTHxHEIGHT such as 3840x2160, got {frame_size!r}") from None
        size = (w, h)
    yolo_names = mot_names = None
    if names:
        parts = [n.strip() for n in names.split(",")]
        yolo_names = dict(enumerate(parts))
        mot_names = {k + 1: n for k, n in enumerate(parts)}

    def load(path: Path, fmt: str):  # noqa: ANN202
        return read_boxes(path, fmt, size, yolo_names if fmt == "yolo" else mot_names)

    pred, gt = load(predictions, pred_format), load(truth, truth_format)
    result = run(frames_from_rows(pred, gt), iou_threshold=iou, class_aware=not class_agnostic)
    if json_out is not None:
        write_output_file(json_out, json.dumps({k: v.to_dict() for k, v in result.items()}, indent=2) + "\n", "--json")
    click.echo(f"{'class':<12} {'gt':>7} {'pred':>7} {'prec':>6} {'recall':>6} {'AP50':>6} {'AP50-95':>7}")
    for name, m in result.items():
        click.echo(
            f"{name:<12} {m.num_gt:>7} {m.num_pred:>7} {m.precision:>6.3f} {m.recall:>6.3f} {m.ap50:>6.3f} {m.ap50_95:>7.3f}"
        )
