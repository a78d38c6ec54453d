"""Settings of a training run of the learned detector (no torch needed to read them).

A config file is YAML with the fields of :class:`TrainConfig`; labelled
images are listed under ``images`` (training) and ``val_images`` (held out
for the per-epoch scores), each ``{path, labels, format, names}`` or a
folder of images with same-named label files.

Example:
    >>> cfg = TrainConfig(out="model.onnx", epochs=2)
    >>> cfg.checkpoint_path.name
    'model.ckpt'
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from dtdata.detect.learned.scenes import HELD_OUT_STYLE, STYLES
from dtdata.errors import RecipeError

__all__ = ["TrainConfig", "LabelSource", "config_from_dict"]


@dataclass(frozen=True)
class LabelSource:
    """Labelled images: one image and its label file, a folder of both, or a video and its labels
    (``mot`` or ``cvat-video``), of which ``frames`` labelled frames are taken, spread evenly."""

    path: str
    labels: str | None = None
    format: str = "yolo-obb"
    names: tuple[str, ...] = ()
    frames: int = 20


@dataclass(frozen=True)
class TrainConfig:
    """One training run.

    Attributes:
        out: The ONNX file written at the end.
        images: Labelled training images.
        val_images: Labelled images held out for the per-epoch scores.
        synthetic_share: Share of crops drawn synthetically (1 where there
            are no labelled images).
        styles: Synthetic style families drawn.
        epochs, steps_per_epoch, batch: Length of the run.
        crop: Side of a training crop in pixels.
        lr: Peak learning rate (AdamW, warm-up then cosine).
        width: Channels at stride 4 of the network.
        car_px_range: Car lengths in pixels that crops are scaled to.
        score_threshold: Centre likelihood for the per-epoch scores and the
            model's default.
        seed: Seed of every random draw.
        val_crops: Held-out crops per kind.
        checkpoint_dir: Where checkpoints go (default: ``out`` with ``.ckpt``).
        threads: torch CPU threads (default: torch's own choice).
        workers: Processes that draw the crops while the model trains (0: none).
        device: ``auto`` (a GPU where there is one), ``cpu`` or ``cuda``.
    """

    out: str | Path = "model.onnx"
    images: tuple[LabelSource, ...] = ()
    val_images: tuple[LabelSource, ...] = ()
    synthetic_share: float = 0.5
    styles: tuple[str, ...] = STYLES
    epochs: int = 30
    steps_per_epoch: int = 100
    batch: int = 16
    crop: int = 256
    lr: float = 3e-3
    width: int = 16
    car_px_range: tuple[float, float] = (12.0, 64.0)
    score_threshold: float = 0.3
    seed: int = 0
    val_crops: int = 64
    checkpoint_dir: str | Path | None = None
    threads: int | None = None
    workers: int = 1
    device: str = "auto"
    extra: dict[str, Any] = field(default_factory=dict, compare=False, repr=False)

    @property
    def checkpoint_path(self) -> Path:
        """The checkpoint folder."""
        if self.checkpoint_dir is not None:
            return Path(self.checkpoint_dir)
        return Path(self.out).with_suffix(".ckpt")

    def __post_init__(self) -> None:
        for s in self.styles:
            if s not in (*STYLES, HELD_OUT_STYLE):
                raise RecipeError(f"styles: unknown style {s!r}; expected some of: {', '.join((*STYLES, HELD_OUT_STYLE))}")
        if not 0.0 <= self.synthetic_share <= 1.0:
            raise RecipeError(f"synthetic_share: expected a share in [0, 1], got {self.synthetic_share}")
        for name in ("epochs", "steps_per_epoch", "batch", "width", "val_crops"):
            if int(getattr(self, name)) < 1:
                raise RecipeError(f"{name}: expected a whole number of at least 1, got {getattr(self, name)}")
        if self.crop < 32 or self.crop % 16:
            raise RecipeError(f"crop: expected a multiple of 16 of at least 32 pixels, got {self.crop}")
        lo, hi = self.car_px_range
        if not 4 <= lo < hi:
            raise RecipeError(f"car_px_range: expected [low, high] with 4 <= low < high, got {list(self.car_px_range)}")
        if self.device not in ("auto", "cpu", "cuda"):
            raise RecipeError(f"device: expected auto, cpu or cuda, got {self.device!r}")


def _sources(value: Any, where: str, base: Path) -> tuple[LabelSource, ...]:
    if value is None:
        return ()
    if not isinstance(value, list):
        raise RecipeError(f"{where}: expected a list of {{path, labels, format, names}}")
    out = []
    for i, v in enumerate(value):
        if isinstance(v, str):
            v = {"path": v}
        if not isinstance(v, dict) or "path" not in v:
            raise RecipeError(f"{where}[{i}]: expected a mapping with at least 'path'")
        unknown = set(v) - {"path", "labels", "format", "names", "frames"}
        if unknown:
            raise RecipeError(
                f"{where}[{i}]: unknown field {sorted(unknown)[0]!r}; expected path, labels, format, names, frames"
            )
        frames = v.get("frames", 20)
        if isinstance(frames, bool) or not isinstance(frames, int) or frames < 1:
            raise RecipeError(f"{where}[{i}].frames: expected a whole number of at least 1, got {frames!r}")
        names = v.get("names") or ()
        if isinstance(names, str):
            names = [n.strip() for n in names.split(",")]
        p = Path(v["path"])
        lab = v.get("labels")
        out.append(
            LabelSource(
                path=str(p if p.is_absolute() else base / p),
                labels=None if lab is None else str(Path(lab) if Path(lab).is_absolute() else base / lab),
                format=str(v.get("format", "yolo-obb")),
                names=tuple(str(n) for n in names),
                frames=frames,
            )
        )
    return tuple(out)


def config_from_dict(data: dict[str, Any], base: Path, where: str = "config") -> TrainConfig:
    """A :class:`TrainConfig` from a parsed YAML mapping; relative paths are taken from ``base``."""
    known = {f.name for f in fields(TrainConfig)} - {"extra"}
    unknown = set(data) - known
    if unknown:
        raise RecipeError(f"{where}: unknown field {sorted(unknown)[0]!r}; expected some of: {', '.join(sorted(known))}")
    d = dict(data)
    d["images"] = _sources(d.get("images"), f"{where}.images", base)
    d["val_images"] = _sources(d.get("val_images"), f"{where}.val_images", base)
    if "styles" in d:
        d["styles"] = tuple(d["styles"])
    if "car_px_range" in d:
        d["car_px_range"] = tuple(float(x) for x in d["car_px_range"])
    if "out" in d and not Path(d["out"]).is_absolute():
        d["out"] = str(base / d["out"])
    try:
        return TrainConfig(**d)
    except TypeError as exc:
        raise RecipeError(f"{where}: {exc}") from None
