"""Training of the learned detector (torch): losses, the loop, checkpoints, validation and export.

:func:`train` runs a :class:`~dtdata.detect.learned.config.TrainConfig`:
every step draws a batch of crops (a share from the labelled images, the
rest synthetic), each from its own seeded generator, so a run gives the
same model whether it runs in one sitting or resumes from a checkpoint.
After every epoch it writes a checkpoint and scores the model on held-out
crops (synthetic crops of their own seed, and crops of the validation
images, never of the training images). At the end it exports ONNX with
the metadata :class:`~dtdata.detect.learned.LearnedDetector` reads.

Losses (CenterNet): penalty-reduced focal loss on the centre heat map
(alpha 2, beta 4), cross-entropy of the class, L1 of log size, of the
doubled-angle direction and of the sub-cell offset at the centre cells.

Runs on a GPU where torch sees one (``device: auto``); the command and the
model are the same on the CPU, only the time differs.
"""

from __future__ import annotations

import io
import json
import logging
import math
import time
import warnings
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from dtdata import __version__
from dtdata.boxes import iou_matrix, oriented_to_axis
from dtdata.detect.learned.config import TrainConfig
from dtdata.detect.learned.decode import decode_heads, suppress
from dtdata.detect.learned.detector import MODEL_FORMAT
from dtdata.detect.learned.model import STRIDE, CenterNet
from dtdata.detect.learned.samples import (
    LabelledImage,
    augment,
    crop_sample,
    encode_targets,
    synthetic_sample,
)
from dtdata.detect.learned.scenes import CLASSES, HELD_OUT_STYLE
from dtdata.errors import InputError

__all__ = ["train", "export_onnx", "MODEL_FORMAT"]

log = logging.getLogger(__name__)



def _device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(name)


def _sample(cfg: TrainConfig, images: list[LabelledImage], epoch: int, index: int, val: bool = False):
    rng = np.random.default_rng([cfg.seed, 1 if val else 0, epoch, index])
    if images and rng.random() >= cfg.synthetic_share:
        item = images[int(rng.integers(len(images)))]
        img, boxes, classes = crop_sample(rng, item, cfg.crop, cfg.car_px_range)
    else:
        style = str(rng.choice(cfg.styles))
        img, boxes, classes = synthetic_sample(rng, cfg.crop, cfg.car_px_range, style)
    return augment(rng, img), boxes, classes


class _Batches(torch.utils.data.Dataset):
    """The batches of one epoch; a worker process draws them while the model trains."""

    def __init__(self, cfg: TrainConfig, images: list[LabelledImage], epoch: int, first_step: int = 0) -> None:
        self.cfg, self.images, self.epoch, self.first = cfg, images, epoch, first_step

    def __len__(self) -> int:
        return self.cfg.steps_per_epoch - self.first

    def __getitem__(self, i: int):
        step = self.first + i
        return [_sample(self.cfg, self.images, self.epoch, step * self.cfg.batch + b) for b in range(self.cfg.batch)]


def _batch(samples: list[tuple[np.ndarray, np.ndarray, np.ndarray]], cfg: TrainConfig, device: torch.device):
    imgs = np.stack([s[0][..., ::-1] for s in samples]).astype(np.float32) / 255.0
    x = torch.from_numpy(np.ascontiguousarray(imgs.transpose(0, 3, 1, 2))).to(device)
    targets = [encode_targets(b, c, cfg.crop, STRIDE) for _, b, c in samples]
    heat = torch.from_numpy(np.stack([t["heat"] for t in targets])).to(device)
    flat = [t["index"] + k * heat.shape[1] * heat.shape[2] for k, t in enumerate(targets)]
    cat = {key: torch.from_numpy(np.concatenate([t[key] for t in targets])).to(device) for key in ("cls", "size", "angle", "offset")}
    cat["index"] = torch.from_numpy(np.concatenate(flat)).to(device)
    return x, heat, cat


def _loss(net: CenterNet, x: torch.Tensor, heat: torch.Tensor, tg: dict[str, torch.Tensor]) -> tuple[torch.Tensor, dict[str, float]]:
    raw = net.forward_raw(x)
    k = net.num_classes
    pred = torch.sigmoid(raw[:, 0]).clamp(1e-4, 1 - 1e-4)
    pos = heat.eq(1.0).float()
    neg = 1.0 - pos
    pos_loss = torch.log(pred) * (1 - pred) ** 2 * pos
    neg_loss = torch.log(1 - pred) * pred**2 * (1 - heat) ** 4 * neg
    n = max(float(pos.sum()), 1.0)
    focal = -(pos_loss.sum() + neg_loss.sum()) / n
    terms = {"heat": focal}
    if len(tg["index"]):
        c = raw.shape[1]
        at = raw.permute(0, 2, 3, 1).reshape(-1, c)[tg["index"]]
        terms["cls"] = F.cross_entropy(at[:, 1 : 1 + k], tg["cls"])
        rest = at[:, 1 + k :]
        terms["size"] = F.l1_loss(rest[:, :2], tg["size"])
        terms["angle"] = F.l1_loss(rest[:, 2:4], tg["angle"])
        terms["offset"] = F.l1_loss(torch.sigmoid(rest[:, 4:6]), tg["offset"])
    weights = {"heat": 1.0, "cls": 0.5, "size": 1.0, "angle": 1.0, "offset": 1.0}
    total = sum(weights[key] * v for key, v in terms.items())
    return total, {key: float(v.detach()) for key, v in terms.items()}


def _score(net: CenterNet, samples: list, device: torch.device, threshold: float) -> dict[str, float]:
    """Class-agnostic precision and recall at IoU 0.5 (axis-aligned hulls) on held-out crops."""
    net.eval()
    tp = fp = fn = 0
    with torch.no_grad():
        for i in range(0, len(samples), 16):
            chunk = samples[i : i + 16]
            imgs = np.stack([s[0][..., ::-1] for s in chunk]).astype(np.float32) / 255.0
            out = net(torch.from_numpy(np.ascontiguousarray(imgs.transpose(0, 3, 1, 2))).to(device)).cpu().numpy()
            for heads, (_, gt, _c) in zip(out, chunk, strict=True):
                boxes, scores, _cls = decode_heads(heads, net.num_classes, STRIDE, threshold)
                boxes = boxes[suppress(boxes, scores)]
                if len(boxes) and len(gt):
                    iou = iou_matrix(oriented_to_axis(boxes), oriented_to_axis(gt))
                    from scipy.optimize import linear_sum_assignment

                    r, c = linear_sum_assignment(-iou)
                    m = int((iou[r, c] >= 0.5).sum())
                else:
                    m = 0
                tp += m
                fp += len(boxes) - m
                fn += len(gt) - m
    net.train()
    p = tp / max(tp + fp, 1)
    r = tp / max(tp + fn, 1)
    return {"precision": round(p, 4), "recall": round(r, 4), "f1": round(2 * p * r / max(p + r, 1e-9), 4)}


def _config_key(cfg: TrainConfig) -> dict[str, Any]:
    d = asdict(cfg)
    for k in ("out", "checkpoint_dir", "threads", "workers", "device"):
        d.pop(k, None)
    return json.loads(json.dumps(d, default=str))


def train(
    cfg: TrainConfig,
    images: list[LabelledImage],
    val_images: list[LabelledImage],
    resume: bool = False,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Train, checkpoint each epoch, export ``cfg.out``; returns the final metrics and history.

    Args:
        cfg: The run's settings.
        images: Labelled training images (may be empty: synthetic only).
        val_images: Labelled images held out for the per-epoch scores.
        resume: Continue from the checkpoint in ``cfg.checkpoint_dir`` (it
            must come from the same settings).
        progress: Called with one line per report.
    """
    say = progress or log.info
    torch.manual_seed(cfg.seed)
    if cfg.threads:
        torch.set_num_threads(int(cfg.threads))
    device = _device(cfg.device)
    net = CenterNet(len(CLASSES), cfg.width).to(device)
    opt = torch.optim.AdamW(net.parameters(), lr=cfg.lr, weight_decay=1e-4)
    total = cfg.epochs * cfg.steps_per_epoch
    warm = min(200, total // 10 + 1)

    def lr_at(step: int) -> float:
        if step < warm:
            return cfg.lr * (step + 1) / warm
        return cfg.lr * 0.5 * (1 + math.cos(math.pi * (step - warm) / max(total - warm, 1)))

    ckdir = cfg.checkpoint_path
    ckdir.mkdir(parents=True, exist_ok=True)
    ck = ckdir / "last.pt"
    history: list[dict[str, Any]] = []
    start_epoch = 0
    key = _config_key(cfg)
    if resume and ck.is_file():
        state = torch.load(ck, map_location=device, weights_only=False)
        if state.get("config") != key:
            raise InputError(f"{ck}: the checkpoint comes from other settings; start again without --resume or use its own settings")
        net.load_state_dict(state["model"])
        opt.load_state_dict(state["optimizer"])
        start_epoch = int(state["epoch"])
        history = list(state.get("history", []))
        say(f"resuming after epoch {start_epoch} of {cfg.epochs} from {ck}")
    val = [_sample(cfg, [], 0, i, val=True) for i in range(cfg.val_crops)]
    held = [_sample_val_real(cfg, val_images, i) for i in range(cfg.val_crops)] if val_images else []
    held_style = [
        (lambda r: (augment(r, (s := synthetic_sample(r, cfg.crop, cfg.car_px_range, HELD_OUT_STYLE))[0]), s[1], s[2]))(
            np.random.default_rng([cfg.seed, 2, i])
        )
        for i in range(cfg.val_crops // 2)
    ]
    net.train()
    t0 = time.perf_counter()
    for epoch in range(start_epoch, cfg.epochs):
        sums: dict[str, float] = {}
        loader = torch.utils.data.DataLoader(
            _Batches(cfg, images, epoch), batch_size=None, shuffle=False, num_workers=cfg.workers,
            collate_fn=lambda x: x, prefetch_factor=4 if cfg.workers else None,
        )  # fmt: skip
        for step, samples in enumerate(loader):
            g = epoch * cfg.steps_per_epoch + step
            for group in opt.param_groups:
                group["lr"] = lr_at(g)
            x, heat, tg = _batch(samples, cfg, device)
            loss, parts = _loss(net, x, heat, tg)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(net.parameters(), 10.0)
            opt.step()
            for k2, v in parts.items():
                sums[k2] = sums.get(k2, 0.0) + v
            if (step + 1) % max(1, cfg.steps_per_epoch // 4) == 0:
                say(f"epoch {epoch + 1}/{cfg.epochs} step {step + 1}/{cfg.steps_per_epoch} loss {loss.item():.3f} ({time.perf_counter() - t0:.0f} s)")
        row: dict[str, Any] = {"epoch": epoch + 1, "loss": {k2: round(v / cfg.steps_per_epoch, 4) for k2, v in sums.items()}}
        row["synthetic"] = _score(net, val, device, cfg.score_threshold)
        if held:
            row["held_out_images"] = _score(net, held, device, cfg.score_threshold)
        row[f"style_{HELD_OUT_STYLE}"] = _score(net, held_style, device, cfg.score_threshold)
        history.append(row)
        _save(ck, {"model": net.state_dict(), "optimizer": opt.state_dict(), "epoch": epoch + 1, "config": key, "history": history})
        say("epoch " + json.dumps(row))
    with (ckdir / "history.json").open("w") as fh:
        json.dump(history, fh, indent=1)
    export_onnx(net.cpu().eval(), cfg, history)
    return {"history": history, "seconds": round(time.perf_counter() - t0, 1)}


def _save(path: Path, state: dict[str, Any]) -> None:
    """A checkpoint written whole or not at all."""
    tmp = path.with_name(f".{path.name}.tmp")
    torch.save(state, tmp)
    tmp.replace(path)


def _sample_val_real(cfg: TrainConfig, images: list[LabelledImage], index: int):
    rng = np.random.default_rng([cfg.seed, 3, index])
    item = images[index % len(images)]
    img, boxes, classes = crop_sample(rng, item, cfg.crop, cfg.car_px_range)
    return img, boxes, classes


def export_onnx(net: CenterNet, cfg: TrainConfig, history: list[dict[str, Any]] | None = None) -> Path:
    """Write the model as ONNX (input ``images`` N x 3 x H x W RGB 0-1, output ``heads``) with its metadata."""
    import onnx

    buf = io.BytesIO()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(
            net, (torch.zeros(1, 3, 128, 128),), buf, input_names=["images"], output_names=["heads"],
            dynamic_axes={"images": {0: "n", 2: "h", 3: "w"}, "heads": {0: "n", 2: "h4", 3: "w4"}},
            dynamo=False, opset_version=17,
        )  # fmt: skip
    model = onnx.load_from_string(buf.getvalue())
    car_px = math.sqrt(cfg.car_px_range[0] * cfg.car_px_range[1])
    meta = {
        "dtdata_model": MODEL_FORMAT,
        "classes": json.dumps(list(CLASSES)),
        "stride": str(STRIDE),
        "car_px": f"{car_px:.2f}",
        "car_px_range": json.dumps(list(cfg.car_px_range)),
        "score_threshold": str(cfg.score_threshold),
        "dtdata_version": __version__,
        "train_config": json.dumps(_config_key(cfg), sort_keys=True),
        "history": json.dumps((history or [])[-1:]),
    }
    for k, v in meta.items():
        entry = model.metadata_props.add()
        entry.key, entry.value = k, v
    out = Path(cfg.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.tmp")
    tmp.write_bytes(model.SerializeToString())
    tmp.replace(out)
    return out
