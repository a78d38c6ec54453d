"""`dtdata train-detector`: train the learned detector and write it as ONNX."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import click

from dtdata.commands._common import check_output_file, handle_errors


@click.command("train-detector")
@click.argument("config", required=False, type=click.Path(dir_okay=False, path_type=Path))
@click.option("--out", "out", type=click.Path(dir_okay=False, path_type=Path), help="The ONNX file to write (default: the config's out).")
@click.option("--images", "images", multiple=True, type=click.Path(path_type=Path), help="A labelled image (labels in the .txt of the same name), a folder of them, or a video with --labels; repeat for more.")
@click.option("--labels", "labels", type=click.Path(path_type=Path), help="The label file of a single --images picture or video, where not beside it.")
@click.option("--format", "fmt", type=click.Choice(["yolo", "yolo-obb", "dota", "cvat-images", "mot", "cvat-video"]), default=None, help="Label format of --images (default yolo-obb; mot or cvat-video for a video).")
@click.option("--names", default=None, metavar="NAME,...", help="Class names of the labels' numeric classes 0, 1, ... (mot: 1, 2, ...; e.g. bus,car,truck for DRIFT).")
@click.option("--frames", "frames", type=click.IntRange(1), default=None, help="Labelled frames taken from a video, spread evenly (default 20).")
@click.option("--epochs", type=click.IntRange(1), default=None, help="Epochs.")
@click.option("--steps", "steps_per_epoch", type=click.IntRange(1), default=None, help="Steps per epoch.")
@click.option("--batch", type=click.IntRange(1), default=None, help="Crops per step.")
@click.option("--synthetic-share", type=click.FloatRange(0, 1), default=None, help="Share of synthetic crops, 0-1.")
@click.option("--seed", type=int, default=None, help="Seed of every random draw.")
@click.option("--device", type=click.Choice(["auto", "cpu", "cuda"]), default=None, help="auto: a GPU where torch sees one.")
@click.option("--threads", type=click.IntRange(1), default=None, help="CPU threads of torch.")
@click.option("--resume", is_flag=True, help="Continue from the last checkpoint of the same settings.")
@handle_errors
def train_detector(
    config: Path | None,
    out: Path | None,
    images: tuple[Path, ...],
    labels: Path | None,
    fmt: str | None,
    names: str | None,
    frames: int | None,
    epochs: int | None,
    steps_per_epoch: int | None,
    batch: int | None,
    synthetic_share: float | None,
    seed: int | None,
    device: str | None,
    threads: int | None,
    resume: bool,
) -> None:
    """Train the learned vehicle detector and write it to --out (ONNX).

    CONFIG is a YAML file of training settings (see docs/detection.md);
    options override it. Crops come from the labelled --images and from
    synthetic scenes drawn on the fly. A checkpoint is written after every
    epoch (beside --out, in OUT.ckpt/), with the per-epoch scores on
    held-out crops; --resume continues from it. Needs torch: pip install
    'dtdata[train]'.
    """
    import yaml

    from dtdata.detect.learned.config import LabelSource, config_from_dict
    from dtdata.errors import MissingDependencyError, RecipeError, UsageError

    data: dict = {}
    base = Path.cwd()
    if config is not None:
        if not config.is_file():
            raise UsageError(f"{config}: training config not found")
        try:
            data = yaml.safe_load(config.read_text(encoding="utf-8")) or {}
        except yaml.YAMLError as exc:
            raise RecipeError(f"{config}: not valid YAML ({str(exc).splitlines()[0]})") from None
        if not isinstance(data, dict):
            raise RecipeError(f"{config}: expected a mapping of training settings")
        base = config.resolve().parent
    try:
        cfg = config_from_dict(data, base, where=str(config or "config"))
    except RecipeError as exc:
        raise RecipeError(str(exc)) from None
    changes: dict = {}
    if out is not None:
        changes["out"] = str(out)
    if images:
        name_list = tuple(n.strip() for n in names.split(",")) if names else ()
        if labels is not None and len(images) != 1:
            raise UsageError("--labels: names the label file of one --images picture; give one --images with it")
        changes["images"] = tuple(
            LabelSource(str(p), None if labels is None else str(labels), fmt or "yolo-obb", name_list, frames or 20)
            for p in images
        )
    elif labels is not None or fmt is not None or names is not None or frames is not None:
        raise UsageError("--labels, --format, --names and --frames describe --images; give --images too")
    for key, value in (("epochs", epochs), ("steps_per_epoch", steps_per_epoch), ("batch", batch),
                       ("synthetic_share", synthetic_share), ("seed", seed), ("device", device), ("threads", threads)):  # fmt: skip
        if value is not None:
            changes[key] = value
    try:
        cfg = dataclasses.replace(cfg, **changes)
    except RecipeError as exc:
        raise UsageError(str(exc)) from None
    if config is None and out is None:
        raise UsageError("--out: required without a config file; name the ONNX file to write")
    check_output_file(Path(cfg.out), "--out")
    from dtdata.detect.learned.data import load_sources
    from dtdata.video import decode

    train_items = load_sources(cfg.images, video=decode)
    val_items = load_sources(cfg.val_images, video=decode)
    if not train_items and cfg.synthetic_share < 1.0:
        cfg = dataclasses.replace(cfg, synthetic_share=1.0)
    try:
        from dtdata.detect.learned.train import train
    except ImportError as exc:
        raise MissingDependencyError(
            f"train-detector needs torch{'' if exc.name == 'torch' else f' ({exc.name or exc} is missing)'}; "
            "install it with: pip install 'dtdata[train]'"
        ) from None
    n_real = sum(len(i.boxes) for i in train_items)
    click.echo(
        f"training on {len(train_items)} labelled images ({n_real} vehicles) and synthetic scenes "
        f"(share {cfg.synthetic_share:g}); {cfg.epochs} epochs of {cfg.steps_per_epoch} steps of {cfg.batch} crops; "
        f"checkpoints in {cfg.checkpoint_path}",
        err=True,
    )
    result = train(cfg, train_items, val_items, resume=resume, progress=lambda s: click.echo(s, err=True))
    last = result["history"][-1] if result["history"] else {}
    click.echo(f"wrote {cfg.out} ({Path(cfg.out).stat().st_size / 1e6:.2f} MB) in {result['seconds']:.0f} s")
    for key, value in last.items():
        if isinstance(value, dict) and "recall" in value:
            click.echo(f"  {key}: precision {value['precision']:.3f} recall {value['recall']:.3f}")
