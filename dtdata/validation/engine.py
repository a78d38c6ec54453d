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

from dtdata.validation.recording import validate_recording, validate_tables
from dtdata.validation.report import Failure, Report
from dtdata.validation.schema import MAX_ROWS, TIME_TOLERANCE_S
from dtdata.validation.tables import validate_table

__all__ = [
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

#: The layouts :func:`validate_path` reads (``dtdata validate --format``).
FORMATS: tuple[str, ...] = tuple(_VALIDATORS)


def validate_path(path: str | Path, fmt: str = "dtdata", *, max_rows: int = MAX_ROWS) -> Report:
    """Validate a dtdata recording, build or dataset, or a highD, inD or NGSIM drop.

    Never raises on bad data: a missing file, a missing column, a cell that
    is not a number or a build from a newer schema are failures in the
    report like any other.

    Args:
        path: dtdata: a recording folder, a build or dataset folder of
            recordings, or one ``<table>.parquet`` file. highd/ind: the
            folder with ``NN_tracks.csv`` ... (or a folder above it).
            ngsim: a CSV file or a folder of them.
        fmt: One of :data:`FORMATS`.
        max_rows: Failing rows listed per (table, column, rule); the rest are counted.

    Returns:
        A :class:`~dtdata.validation.report.Report`; ``report.ok`` is False
        when any error (not warning) was found; a ``missing-table`` failure
        on table ``recording`` when the path holds nothing of the layout.

    Raises:
        ValueError: ``fmt`` is not one of :data:`FORMATS`.

    Example:
        >>> validate_path("/nonexistent", "ngsim").by_rule()
        {'missing-table': 1}
    """
    if fmt not in _VALIDATORS:
        raise ValueError(f"unknown format {fmt!r}; expected one of: {', '.join(FORMATS)}")
    module, name = _VALIDATORS[fmt].split(":")
    validator = getattr(import_module(module), name)
    return validator(Path(path), max_rows=max_rows)
