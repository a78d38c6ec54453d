"""External formats: highD, inD, NGSIM, MOTChallenge and plain CSV.

Each format is one module with an :class:`~dtdata.formats._common.Exporter`
(registered in :data:`dtdata.registry.PLUGINS` under ``"exporter"``) that
writes a build's recordings and reads such files back into dtdata tables.

Example:
    >>> from dtdata.formats import export_build, read_export_folder
    >>> export_build("build/demo", "highd", "exports/highd")  # doctest: +SKIP
    >>> recordings = read_export_folder("exports/highd", "highd")  # doctest: +SKIP
"""

from __future__ import annotations

from pathlib import Path

from dtdata.formats._common import Exporter, Recording, export_build, read_build

__all__ = ["Exporter", "Recording", "export_build", "read_build", "read_export_folder"]


def read_export_folder(folder: str | Path, fmt: str) -> list[Recording]:
    """Read a folder in format ``fmt`` (an exporter name) back into dtdata tables.

    Raises:
        RecipeError: ``fmt`` is not a registered exporter.
        InputError: A file is missing or unreadable.
    """
    from dtdata.registry import resolve

    return resolve("exporter", fmt)().read(folder)
