"""`dtdata detect`: run the learned detector on an image or a video and write its boxes."""

from __future__ import annotations

import logging
import shutil
from pathlib import Path

import click

from dtdata.commands._common import ProgressPrinter, check_output_file, handle_errors

log = logging.getLogger(__name__)

_IMAGES = (".jpg", ".jpeg", ".png", ".bmp", ".tif", ".tiff")


@click.command()
@click.argument("source", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--out", "out", required=True, type=click.Path(path_type=Path), help="Output: a MOT txt file, or for yolo-obb a .txt (image) or a folder of per-frame .txt (video).")
@click.option("--model", type=click.Path(dir_okay=False, path_type=Path), default=None, help="A model in dtdata's layout (default: the shipped one).")
@click.option("--format", "fmt", type=click.Choice(["mot", "yolo-obb"]), default="mot", show_default=True, help="Output format.")
@click.option("--gsd", type=click.FloatRange(0, min_open=True), default=None, metavar="M_PER_PX", help="Ground sampling distance (metres per pixel); sets the scale the model runs at.")
@click.option("--scale", type=click.FloatRange(0.05, 8), default=None, help="Resize factor of the frames (instead of --gsd).")
@click.option("--score", "score", type=click.FloatRange(0, 1), default=None, help="Lowest score kept (default: the model's).")
@click.option("--names", default=None, metavar="NAME,...", help="Class order of the yolo-obb output (class 0, 1, ...); default: the model's classes. Boxes of other classes are left out.")
@click.option("--frames", "frames", default=None, metavar="A:B", help="For a video: frames A to B-1 only (0-based).")
@click.pass_context
@handle_errors
def detect(
    ctx: click.Context,
    source: Path,
    out: Path,
    model: Path | None,
    fmt: str,
    gsd: float | None,
    scale: float | None,
    score: float | None,
    names: str | None,
    frames: str | None,
) -> None:
    """Detect vehicles in SOURCE (an image or a video) with the learned detector.

    Boxes are oriented (centre, length, width, angle). MOT output holds
    their axis-aligned hulls, one row per box (frame, -1, left, top,
    width, height, score, class: 1 car, 2 van, 3 truck, 4 bus,
    5 motorcycle); yolo-obb holds the four corners, normalised, and the
    score. Without --gsd or --scale the scale comes from the first frame:
    it runs at trial scales until cars are found, and the median car's
    length sets the scale (cars 12-150 px long).
    """
    from dtdata.building.output import write_text_atomic
    from dtdata.detect.learned import LearnedDetector
    from dtdata.errors import InputError, UsageError

    if not source.is_file():
        raise InputError(f"{source}: not found; expected an image or a video")
    is_image = source.suffix.lower() in _IMAGES
    per_frame_folder = fmt == "yolo-obb" and not is_image
    if per_frame_folder:
        if out.exists() and not out.is_dir():
            raise UsageError(f"--out {out}: is a file; yolo-obb output of a video is a folder of per-frame .txt files")
        if not out.parent.is_dir():
            raise UsageError(f"--out {out}: the folder {out.parent} does not exist; create it first")
    else:
        check_output_file(out, "--out")
    start, stop = 0, None
    if frames is not None:
        try:
            a, b = frames.split(":")
            start, stop = int(a or 0), (int(b) if b else None)
        except ValueError:
            raise UsageError(f"--frames: expected A:B (0-based, B excluded), got {frames!r}") from None
    det = LearnedDetector(model, score_threshold=score, gsd=gsd, scale=scale)
    order = [n.strip() for n in names.split(",")] if names else list(det.classes)
    from dtdata.formats.detections import DTDATA_CLASS_IDS
    from dtdata.formats.labels import yolo_obb_lines

    mot_id = {v: k for k, v in DTDATA_CLASS_IDS.items()}
    left_out: dict[str, int] = {}
    rows: list[str] = []
    files: dict[str, str] = {}

    estimate = gsd is None and scale is None

    def emit(index: int, frame) -> int:  # noqa: ANN001
        nonlocal estimate
        if estimate:
            # No ground size given: the scale comes from the cars of the first frame.
            estimate = False
            det.scale, length, n = det.estimate_scale(frame)
            if n:
                log.info("scale %.3g: the median of %d cars is %.1f px long (the model runs at %.1f px)", det.scale, n, length, det.car_px)
            else:
                log.warning("%s: too few cars found to choose a scale; the frames run at their own size (give --gsd)", source)
        d = det.detect(frame, index, space="frame")
        keep = [i for i, lab in enumerate(d.labels) if (str(lab) in order if fmt == "yolo-obb" else str(lab) in mot_id)]
        for lab in d.labels:
            if fmt == "yolo-obb" and str(lab) not in order:
                left_out[str(lab)] = left_out.get(str(lab), 0) + 1
        import numpy as np

        d = d.select(np.array(keep, np.int64))
        h, w = frame.shape[:2]
        if fmt == "yolo-obb":
            lines = yolo_obb_lines(d, (w, h), order)
            files[f"{source.stem}_{index}.txt"] = "".join(ln + "\n" for ln in lines)
        else:
            for b, s, lab in zip(d.boxes, d.scores, d.labels, strict=True):
                rows.append(
                    f"{index + 1},-1,{b[0] + 0.5:.2f},{b[1] + 0.5:.2f},{b[2] - b[0]:.2f},{b[3] - b[1]:.2f},{s:.4f},{mot_id[str(lab)]},-1,-1"
                )
        return len(d)

    total = 0
    if is_image:
        import cv2

        img = cv2.imread(str(source), cv2.IMREAD_COLOR)
        if img is None:
            raise InputError(f"{source}: cannot read the image; expected a JPEG, PNG, BMP or TIFF picture")
        total = emit(0, img)
        n_frames = 1
    else:
        from dtdata.video.decode import iter_frames, probe

        info = probe(source)
        end = info.num_frames if stop is None else min(stop, info.num_frames)
        quiet = (ctx.find_root().obj or {}).get("quiet", False)
        bar = ProgressPrinter(enabled=not quiet)
        n_frames = 0
        for index, frame in iter_frames(source, start, end):
            total += emit(index, frame)
            n_frames += 1
            bar(source.stem, "detect", n_frames, max(end - start, 0))
    for lab, n in sorted(left_out.items()):
        log.warning("%d boxes of class %s were left out: it is not in --names (%s)", n, lab, ", ".join(order))
    if fmt == "yolo-obb" and is_image:
        write_text_atomic(out, next(iter(files.values()), ""))
    elif per_frame_folder:
        staging = out.with_name(f".{out.name}.tmp")
        shutil.rmtree(staging, ignore_errors=True)
        staging.mkdir()
        for name, text in files.items():
            (staging / name).write_text(text, encoding="utf-8")
        if out.exists():
            shutil.rmtree(out)
        staging.rename(out)
    else:
        write_text_atomic(out, "".join(r + "\n" for r in rows))
    click.echo(f"{total} vehicles in {n_frames} frame{'s' if n_frames != 1 else ''} -> {out} (scale {det.scale:.3g})")
