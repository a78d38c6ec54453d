"""Validation of data drops, kept for the code that imports it from here.

The one engine is :func:`dtdata.validation.engine.validate_path`;
:func:`validate_drop` is that same function. The layouts live in
:mod:`dtdata.validation.highd`, :mod:`~dtdata.validation.ind`,
:mod:`~dtdata.validation.ngsim` and :mod:`~dtdata.validation.builds`, the
column specs and CSV reading in :mod:`dtdata.validation.columns`.

Example:
    >>> validate_drop("/nonexistent", "highd").by_rule()
    {'missing-table': 1}
"""

from __future__ import annotations

from dtdata.validation.checks import LENGTH_RANGE
from dtdata.validation.columns import Spec, read_csv_checked
from dtdata.validation.engine import FORMATS
from dtdata.validation.engine import validate_path as validate_drop
from dtdata.validation.highd import HIGHD, LANE_MARGIN
from dtdata.validation.ind import IND
from dtdata.validation.ngsim import FEET, NGSIM, NGSIM_HEADERLESS

__all__ = [
    "validate_drop",
    "FORMATS",
    "Spec",
    "read_csv_checked",
    "HIGHD",
    "IND",
    "NGSIM",
    "NGSIM_HEADERLESS",
    "FEET",
    "LANE_MARGIN",
    "LENGTH_RANGE",
]
