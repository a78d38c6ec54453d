"""The validation engine: one entry point for every layout, behind ``dtdata validate`` and :func:`dtdata.validate`.

:func:`validate_path` picks the layout's validator and returns its
:class:`~dtdata.validation.report.Report`:

========= ================================================================
``fmt``   checks (``docs/validation.md``)
========= ================================================================
dtdata    :mod:`dtdata.validation.builds`: a recording, build, dataset or
          table file (Parquet, or a CSV export) against the schemas, the
          tables against each other, neighbours, plausibility, versions
highd     :mod:`dtdata.validation.highd`
ind       :mod:`dtdata.validation.ind`
ngsim     :mod:`dtdata.validation.ngsim`
========= ================================================================

Each layout validates exactly what ``path`` names (a highD file: that
recording; a folder: the recordings in it) and says which files it read:
the report of :func:`validate_path` is a :class:`CheckedReport`, whose
``checked`` lists them, also in its text and JSON.

The layouts' validators are imported on use. The schema layer alone (what
a build checks before it keeps a recording) is
:func:`~dtdata.validation.recording.validate_recording`; it and
:func:`validate_table`, :func:`validate_tables`, :class:`Report` and
:class:`Failure` are importable from here as before.

Example:
    >>> validate_path("/nonexistent").by_rule()
    {'missing-table': 1}
    >>> validate_path("/nonexistent", "highd").failures[0].table
    'recording'
"""

from __future__ import annotations

from importlib import import_module
from pathlib import Path
from typing import Any

from dtdata.validation.recording import validate_recording, validate_tables
from dtdata.validation.report import Failure, Report
from dtdata.validation.schema import MAX_ROWS, TIME_TOLERANCE_S
from dtdata.validation.tables import validate_table

__all__ = [
    "CheckedReport",
    "FORMATS",
    "MAX_ROWS",
    "TIME_TOLERANCE_S",
    "Failure",
    "Report",
    "validate_path",
    "validate_recording",
    "validate_table",
    "validate_tables",
]

#: Layout name -> ``module:function`` of its validator, imported on use.
_VALIDATORS = {
    "dtdata": "dtdata.validation.builds:validate_build",
    "highd": "dtdata.validation.highd:validate_highd",
    "ind": "dtdata.validation.ind:validate_ind",
    "ngsim": "dtdata.validation.ngsim:validate_ngsim",
}

#: Layout name -> ``module:function`` giving the files its validator reads for a path.
_INPUTS = {
    "dtdata": "dtdata.validation.builds:inputs",
    "highd": "dtdata.validation.highd:inputs",
    "ind": "dtdata.validation.ind:inputs",
    "ngsim": "dtdata.validation.ngsim:inputs",
}

#: The layouts :func:`validate_path` reads (``dtdata validate --format``).
FORMATS: tuple[str, ...] = tuple(_VALIDATORS)

#: Folders named one per line in :meth:`CheckedReport.to_text`; the rest are counted.
CHECKED_LINES = 20


class CheckedReport(Report):
    """A :class:`Report` that also names the files the validation read (``checked``).

    ``to_text()`` starts with them (one line per folder), ``to_dict()`` has
    them under ``"checked"`` (paths as strings, as named on the command line).

    Example:
        >>> r = CheckedReport(checked=[Path("d/01_tracks.csv"), Path("d/01_tracksMeta.csv")])
        >>> r.to_text().splitlines()[0]
        'checked d: 01_tracks.csv, 01_tracksMeta.csv'
        >>> CheckedReport(named=Path("notes.txt")).to_text().splitlines()[0]
        'checked notes.txt: no files of this layout'
    """

    def __init__(self, max_rows: int = MAX_ROWS, checked: list[Path] | None = None, named: Path | None = None) -> None:
        super().__init__(max_rows)
        self.checked: list[Path] = list(checked or [])
        self.named = named

    def checked_lines(self, limit: int = CHECKED_LINES) -> list[str]:
        """``checked FOLDER: file, file, ...`` per folder, in order; ``checked PATH: no files ...`` when none."""
        if not self.checked:
            return [f"checked {self.named or '-'}: no files of this layout"]
        folders: dict[Path, list[str]] = {}
        for f in self.checked:
            folders.setdefault(f.parent, []).append(f.name)
        lines = [f"checked {folder}: {', '.join(names)}" for folder, names in folders.items()]
        if len(lines) > limit:
            lines = lines[:limit] + [f"checked {len(lines) - limit} more folder(s) (see --json for every file)"]
        return lines

    def to_text(self, limit: int | None = 50) -> str:
        return "\n".join([*self.checked_lines(), super().to_text(limit)])

    def to_dict(self) -> dict[str, Any]:
        return {"checked": [str(f) for f in self.checked], **super().to_dict()}


def validate_path(path: str | Path, fmt: str = "dtdata", *, max_rows: int = MAX_ROWS) -> Report:
    """Validate a dtdata recording, build or dataset, or a highD, inD or NGSIM drop.

    Never raises on bad data: a missing file, a missing column, a cell that
    is not a number or a build from a newer schema are failures in the
    report like any other.

    Args:
        path: dtdata: a recording folder, a build or dataset folder of
            recordings, or one ``<table>.parquet`` file. highd/ind: the
            folder with ``NN_tracks.csv`` ... (all its recordings), a folder
            above it, or one of the files (that recording only).
            ngsim: a CSV file or a folder of them.
        fmt: One of :data:`FORMATS`.
        max_rows: Failing rows listed per (table, column, rule); the rest are counted.

    Returns:
        A :class:`CheckedReport`: the failures, and in ``checked`` the files
        read; ``report.ok`` is False when any error (not warning) was found;
        a ``missing-table`` failure on table ``recording`` when the path
        holds nothing of the layout.

    Raises:
        ValueError: ``fmt`` is not one of :data:`FORMATS`.

    Example:
        >>> validate_path("/nonexistent", "ngsim").by_rule()
        {'missing-table': 1}
    """
    if fmt not in _VALIDATORS:
        raise ValueError(f"unknown format {fmt!r}; expected one of: {', '.join(FORMATS)}")
    path = Path(path)
    module, name = _VALIDATORS[fmt].split(":")
    found = getattr(import_module(module), name)(path, max_rows=max_rows)
    module, name = _INPUTS[fmt].split(":")
    report = CheckedReport(max_rows, checked=getattr(import_module(module), name)(path), named=path)
    report.extend(found)
    return report
