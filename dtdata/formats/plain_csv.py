"""dtdata's own tables as CSV, for spreadsheet users.

One folder per recording, ``<recordingId>/tracks.csv``, ``tracksMeta.csv``
and ``recordingMeta.csv``, with exactly the schema's columns, names, order
and units (0-based frames, metres, seconds). A missing value is an empty
cell; booleans are ``true``/``false``; numbers are written with enough
digits to read back to the same float.

Example:
    >>> from dtdata.formats._common import export_build
    >>> export_build("build/demo", "csv", "exports/csv")  # doctest: +SKIP
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from dtdata.errors import InputError
from dtdata.formats._common import Exporter, Recording, write_csv
from dtdata.validation.schema import TABLES, columns, may_lack

__all__ = ["CsvExporter", "read_table_csv"]


def _for_csv(table: str, df: pd.DataFrame) -> pd.DataFrame:
    out = {}
    for c in columns(table):
        if c.name not in df and may_lack(c, None):
            continue  # a build of an earlier schema version, written as it is
        s = df[c.name]
        if c.kind == "boolean":
            out[c.name] = s.map({True: "true", False: "false"}).astype(object)
        elif c.kind == "integer":
            out[c.name] = pd.to_numeric(s, errors="coerce").astype("Int64")
        else:
            out[c.name] = s
    return pd.DataFrame(out)


def read_table_csv(path: Path, table: str) -> pd.DataFrame:
    """Read one ``<table>.csv`` written by :class:`CsvExporter` into typed columns.

    A column added in a later schema version (``x-since``) may be absent: an
    export of an older build lacks it.

    Raises:
        InputError: The file is missing, a column is absent, or a cell cannot
            be read as the column's type (names the row and column).
    """
    if not path.is_file():
        raise InputError(f"{path}: file not found; expected {table}.csv of a dtdata CSV export")
    try:
        raw = pd.read_csv(path, dtype=str, keep_default_na=False)
    except (ValueError, OSError) as exc:
        raise InputError(f"{path}: cannot read as CSV: {exc}") from None
    out = {}
    for c in columns(table):
        if c.name not in raw.columns and may_lack(c, None):
            continue  # an export of a build of an earlier schema version
        if c.name not in raw.columns:
            raise InputError(f"{path}: column {c.name!r} is missing")
        text = raw[c.name]
        empty = text == ""
        if c.kind == "string":
            out[c.name] = text.where(~empty, None).astype(object)
            continue
        if c.kind == "boolean":
            values = text.str.lower().map({"true": True, "false": False})
        else:
            values = pd.to_numeric(text.where(~empty, None), errors="coerce")
        bad = values.isna() & ~empty
        if bad.any():
            row = int(np.flatnonzero(bad.to_numpy())[0])
            raise InputError(
                f"{path}: row {row} (line {row + 2}), column {c.name}: {text.iloc[row]!r} is not a {c.kind} value"
            )
        if c.kind == "integer":
            values = values.astype("Int64") if values.isna().any() else values.astype(np.int64)
        elif c.kind == "boolean":
            values = values.astype(object) if values.isna().any() else values.astype(bool)
        out[c.name] = values
    return pd.DataFrame(out)


class CsvExporter(Exporter):
    """Plain CSV copies of dtdata's three tables, one folder per recording."""

    name = "csv"
    summary = "dtdata's own tables as CSV: same columns, units and 0-based frames"

    def write(self, recordings: Sequence[Recording], folder: Path) -> list[Path]:
        """Write ``<recordingId>/<table>.csv`` for every recording."""
        written = []
        for rec in recordings:
            sub = folder / rec.recording_id
            sub.mkdir()
            for table in TABLES:
                path = sub / f"{table}.csv"
                write_csv(_for_csv(table, getattr(rec, table)), path)
                written.append(path)
        return written

    def read(self, folder: str | Path) -> list[Recording]:
        """Read every ``<recordingId>/`` folder of a CSV export."""
        folder = Path(folder)
        subs = sorted(p for p in folder.iterdir() if p.is_dir() and (p / "tracks.csv").is_file())
        if not subs:
            raise InputError(f"{folder}: no <recording>/tracks.csv found; expected a dtdata CSV export")
        out = []
        for sub in subs:
            tables = [read_table_csv(sub / f"{t}.csv", t) for t in TABLES]
            out.append(Recording(sub.name, *tables, folder=sub))
        return out
