"""Validation: tables in, a report of every failure (file, row, column, reason code) out.

One engine, :func:`dtdata.validation.engine.validate_path`, is behind both
``dtdata validate`` and :func:`dtdata.validate`. The modules:

- :mod:`dtdata.validation.engine`: the entry point; picks the layout's
  validator (``dtdata``, ``highd``, ``ind``, ``ngsim``);
- :mod:`dtdata.validation.report`: :class:`~dtdata.validation.report.Failure`
  and :class:`~dtdata.validation.report.Report`;
- :mod:`dtdata.validation.schema`: ``schemas/*.json`` -> column records, the
  pyarrow schema, schema-conforming Arrow tables, the reason codes and the
  column reference in ``docs/tables.md``;
- :mod:`dtdata.validation.tables`: one dtdata table against its schema;
- :mod:`dtdata.validation.recording`: a dtdata recording's tables against
  each other (the schema layer a build checks before keeping a recording);
- :mod:`dtdata.validation.checks`: the cross-table checks every layout
  shares (keys, tracks against tracksMeta, frames, counts, neighbours, units);
- :mod:`dtdata.validation.columns`: CSV files column by column against a
  format's :class:`~dtdata.validation.columns.Spec`, and the shared checks
  worded in file lines;
- :mod:`dtdata.validation.builds`: dtdata recordings, builds and datasets
  (Parquet or CSV) with neighbours, plausibility and schema versions;
- :mod:`dtdata.validation.highd`, :mod:`dtdata.validation.ind`,
  :mod:`dtdata.validation.ngsim`: the third-party drops;
- :mod:`dtdata.validation.drops`: the former drops module's names, re-exported.

Importing this package imports none of them; the entry points below are
imported from their modules on first use.
"""

from __future__ import annotations

from importlib import import_module
from typing import Any

#: Names importable from the package (as from the former ``dtdata/validation.py``) -> their module.
_LAZY = {
    "validate_path": "dtdata.validation.engine",
    "validate_recording": "dtdata.validation.recording",
    "validate_table": "dtdata.validation.tables",
    "validate_tables": "dtdata.validation.recording",
    "Failure": "dtdata.validation.report",
    "Report": "dtdata.validation.report",
}

__all__ = sorted(_LAZY)


def __getattr__(name: str) -> Any:
    if name not in _LAZY:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(import_module(_LAZY[name]), name)
