"""dtdata: vehicle trajectory datasets from hovering-drone traffic video.

The public API is small and imports its heavy parts only when used:

- :func:`build` runs a recipe and writes per-recording Parquet tables;
- :func:`load` reads a recording (or a whole dataset) back as DataFrames;
- :func:`validate` checks a recording or dataset folder against the schemas.

Example:
    >>> import dtdata
    >>> result = dtdata.build("recipes/demo.yaml")  # doctest: +SKIP
    >>> tables = dtdata.load("build/demo/demo01")  # doctest: +SKIP
    >>> tables.tracks[["trackId", "frame", "speed"]].head()  # doctest: +SKIP
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

__all__ = ["__version__", "build", "load", "validate"]

if TYPE_CHECKING:
    from pathlib import Path

    from dtdata.io import Tables
    from dtdata.pipeline import BuildResult, Progress
    from dtdata.validation.engine import Report


def build(recipe: Any, out: str | Path | None = None, progress: Progress | None = None, **options: Any) -> BuildResult:
    """Build a recipe; see :func:`dtdata.pipeline.build` (``jobs``, ``executor``, ``address``, ``force``)."""
    from dtdata.pipeline import build as _build

    return _build(recipe, out=out, progress=progress, **options)


def load(path: str | Path) -> Tables:
    """Load a recording or dataset folder; see :func:`dtdata.io.load`."""
    from dtdata.io import load as _load

    return _load(path)


def validate(path: str | Path) -> Report:
    """Validate a recording or dataset folder; see :func:`dtdata.validation.engine.validate_path`."""
    from dtdata.validation.engine import validate_path

    return validate_path(path)
