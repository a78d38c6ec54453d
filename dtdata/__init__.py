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

__version__ = "0.2.0"

__all__ = ["__version__", "build", "load", "validate"]

if TYPE_CHECKING:
    from pathlib import Path

    from dtdata.io import Tables
    from dtdata.pipeline import BuildResult, Progress
    from dtdata.validation.report import Report


def build(recipe: Any, out: str | Path | None = None, progress: Progress | None = None, **options: Any) -> BuildResult:
    """Build a recipe; see :func:`dtdata.pipeline.build` (``jobs``, ``executor``, ``address``, ``force``)."""
    from dtdata.pipeline import build as _build

    return _build(recipe, out=out, progress=progress, **options)


def load(path: str | Path) -> Tables:
    """Load a recording or dataset folder; see :func:`dtdata.io.load`."""
    from dtdata.io import load as _load

    return _load(path)


def validate(path: str | Path, fmt: str = "dtdata") -> Report:
    """Validate a recording, build or dataset, or a highD, inD or NGSIM drop, as ``dtdata validate`` does.

    The same engine as the command line (:func:`dtdata.validation.engine.validate_path`):
    the same checks and the same report for every input.

    Args:
        path: A recording folder, a build or dataset folder, a table file,
            or the folder (file) of a drop.
        fmt: ``dtdata``, ``highd``, ``ind`` or ``ngsim`` (``--format``).

    Returns:
        A :class:`~dtdata.validation.report.Report` of every failure;
        ``report.ok`` is False when any error (not warning) was found.

    Raises:
        ValueError: ``fmt`` is not one of those.

    Example:
        >>> report = dtdata.validate("build/demo")  # doctest: +SKIP
        >>> report.ok, report.by_rule()  # doctest: +SKIP
        (True, {})
    """
    from dtdata.validation.engine import validate_path

    return validate_path(path, fmt)
