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
#: Formats of PREDICTIONS: :data:`dtdata.formats.detections.FORMATS` (kept here so that
#: ``--help`` imports no reader).
_BOX_FORMATS = ["mot", "visdrone", "yolo", "yolo-obb", "dota", "cvat-video", "cvat-images", "cvat-mot"]
_TRUTH_FORMATS = ["mot", "yolo", "yolo-obb", "dota", "cvat-images", "cvat-video"]
_ORIENTED_HINT = "yolo-obb, dota, or CVAT XML with rotated boxes or polygons"


def _metrics_table(result: dict) -> list[str]:
    lines = [f"{'class':<12} {'gt':>7} {'pred':>7} {'prec':>6} {'recall':>6} {'AP50':>6} {'AP50-95':>7}"]
    for name, m in result.items():
        lines.append(
            f"{name:<12} {m.num_gt:>7} {m.num_pred:>7} {m.precision:>6.3f} {m.recall:>6.3f} {m.ap50:>6.3f} {m.ap50_95:>7.3f}"
        )
    return lines


def _confusion_lines(table) -> list[str]:  # noqa: ANN001 - a ConfusionTable
    truth = sorted(set(table.counts) | set(table.missed))
    pred = sorted({p for row in table.counts.values() for p in row} | set(table.false))
    corner = "truth \\ pred"
    width = max([len(corner), *(len(t) for t in truth), len("false")])
    cols = [max(6, len(p)) for p in pred]
    head = f"{corner:<{width}} " + " ".join(f"{p:>{c}}" for p, c in zip(pred, cols, strict=True)) + f" {'missed':>6}"
    lines = [head]
    for t in truth:
        row = table.counts.get(t, {})
        cells = " ".join(f"{row.get(p, 0):>{c}}" for p, c in zip(pred, cols, strict=True))
        lines.append(f"{t:<{width}} {cells} {table.missed.get(t, 0):>6}")
    cells = " ".join(f"{table.false.get(p, 0):>{c}}" for p, c in zip(pred, cols, strict=True))
    lines.append(f"{'false':<{width}} {cells} {'':>6}")
    return lines


@evaluate.command("detections")
@click.argument("predictions", type=click.Path(exists=True, path_type=Path))
@click.option("--truth", "truth", type=click.Path(exists=True, path_type=Path), required=True, help="Ground truth: MOTChallenge gt.txt (e.g. from `dtdata synth`), a YOLO or YOLO OBB label file or folder of per-frame files, DOTA txt, or CVAT XML.")
@click.option("--format", "pred_format", type=click.Choice(_BOX_FORMATS), default="mot", show_default=True, help="Format of PREDICTIONS (yolo-obb may carry a 10th column, the confidence).")
@click.option("--truth-format", type=click.Choice(_TRUTH_FORMATS), default="mot", show_default=True, help="Format of --truth.")
@click.option("--frame-size", default=None, metavar="WxH", help="Frame size in pixels; needed for YOLO and YOLO OBB files (normalised boxes).")
@click.option("--names", default=None, metavar="NAME,...", help="Class names of numeric classes 0, 1, ... in YOLO and YOLO OBB files (and 1, 2, ... in MOT files); a class without a name is an error.")
@click.option("--iou", type=click.FloatRange(0, 1, min_open=True), default=0.5, show_default=True, help="IoU for precision and recall.")
@click.option("--iou-kind", type=click.Choice(["axis", "oriented", "both"]), default=None, help="IoU of the axis-aligned boxes, of the oriented boxes, or both tables. Default: both when predictions and truth both have oriented boxes, else axis.")
@click.option("--class-agnostic", is_flag=True, help="Match boxes regardless of class.")
@click.option("--json", "json_out", type=click.Path(dir_okay=False, path_type=Path), help="Also write the metrics as JSON: the axis-IoU metrics by class at the top level, beside them \"oriented\" (by class), \"confusion\" and \"heading\".")
@handle_errors
def evaluate_detections(
    predictions: Path,
    truth: Path,
    pred_format: str,
    truth_format: str,
    frame_size: str | None,
    names: str | None,
    iou: float,
    iou_kind: str | None,
    class_agnostic: bool,
    json_out: Path | None,
) -> None:
    """Precision, recall and AP of PREDICTIONS against --truth, per class.

    Prints precision and recall at --iou, AP@0.5 and AP@0.5:0.95 (COCO,
    101 recall points) for every class and over all, with the IoU of the
    axis-aligned boxes, of the oriented boxes, or both; then the classes
    of class-agnostic matches (a confusion table) and, when both sides have
    oriented boxes, how often their long axes agree within 10 degrees.
    """
    from dtdata.detect.metrics import (
        HEADING_WITHIN_DEG,
        confusion_table,
        frames_from_rows,
        heading_errors,
        heading_summary,
    )
    from dtdata.detect.metrics import evaluate_detections as run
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
        return read_boxes(path, fmt, size, yolo_names if fmt in ("yolo", "yolo-obb") else mot_names)

    pred, gt = load(predictions, pred_format), load(truth, truth_format)
    both_oriented = pred.oriented is not None and gt.oriented is not None
    if iou_kind is None:
        iou_kind = "both" if both_oriented else "axis"
    kinds = ["axis", "oriented"] if iou_kind == "both" else [iou_kind]
    if "oriented" in kinds and not both_oriented:
        side, fmt = ("PREDICTIONS", pred_format) if pred.oriented is None else ("--truth", truth_format)
        raise UsageError(f"--iou-kind {iou_kind}: {side} ({fmt}) have no oriented boxes; oriented boxes come from {_ORIENTED_HINT}")
    frames = frames_from_rows(pred, gt)
    results = {k: run(frames, iou_threshold=iou, class_aware=not class_agnostic, iou_kind=k) for k in kinds}
    match_kind = kinds[-1]
    confusion = confusion_table(frames, iou, match_kind)
    heading = heading_summary(heading_errors(frames, iou, match_kind)) if both_oriented else None
    if json_out is not None:
        axis = results["axis"] if "axis" in results else run(frames, iou_threshold=iou, class_aware=not class_agnostic)
        data: dict = {k: v.to_dict() for k, v in axis.items()}
        if "oriented" in results:
            data["oriented"] = {k: v.to_dict() for k, v in results["oriented"].items()}
        data["confusion"] = {"iou_kind": match_kind, **confusion.to_dict()}
        if heading is not None:
            data["heading"] = {"iou_kind": match_kind, **heading}
        write_output_file(json_out, json.dumps(data, indent=2) + "\n", "--json")
    for k in kinds:
        click.echo(f"{k} IoU >= {iou:g}")
        for line in _metrics_table(results[k]):
            click.echo(line)
        click.echo("")
    click.echo(f"confusion (matched regardless of class, {match_kind} IoU >= {iou:g}):")
    for line in _confusion_lines(confusion):
        click.echo(line)
    if heading is not None:
        share = heading["share_within"]
        shown = "n/a" if heading["matched"] == 0 else f"{100 * share:.1f} %"
        click.echo(f"heading within {HEADING_WITHIN_DEG:g}°: {shown} of {heading['matched']} matched")
