"""Table schemas: ``schemas/*.json`` -> pyarrow schema, conversion and validation.

The JSON Schema files in ``schemas/`` (one per table, each describing one
row) are the one place where a column is defined. This module turns them
into :class:`Column` records and a :class:`pyarrow.Schema`, converts pandas
DataFrames to schema-conforming Arrow tables (:func:`to_arrow`) and renders
the column reference in ``docs/tables.md`` (``python -m dtdata.validation.schema
--markdown``). Validation against the same files lives in
:mod:`dtdata.validation.engine`.
"""

from __future__ import annotations

import argparse
import copy
import functools
import json
import logging
import sys
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import jsonschema
import numpy as np
import pandas as pd
import pyarrow as pa

from dtdata.errors import SchemaError
from dtdata.resources import schema_file

logger = logging.getLogger(__name__)

TABLES: tuple[str, ...] = ("tracks", "tracksMeta", "recordingMeta")
"""The tables of a recording, in the order they are written and checked."""

EXTRA_TABLES: tuple[str, ...] = ("frames",)
"""Further per-recording tables: written by a build, validated when present."""

RULE_DESCRIPTIONS: tuple[tuple[str, str], ...] = (
    ("missing-table", "a table file is absent, or a path holds no recording"),
    ("unreadable", "a table file cannot be read as Parquet"),
    ("missing-column", "a schema column is absent"),
    ("extra-column", "a column is not in the schema, or appears more than once"),
    (
        "type",
        "a column or value has the wrong type: text in a number column, 1.5 in an integer column, an infinite number",
    ),
    ("null", "a missing value (null or NaN) in a column that does not allow one"),
    ("minimum", "a value below `minimum`, or not above `exclusiveMinimum`"),
    ("maximum", "a value above `maximum`"),
    ("enum", "a value outside the column's allowed set"),
    ("pattern", "a text value that does not match the column's pattern"),
    (
        "duplicate-key",
        "a repeated primary key; the failure is at the later row and names the first",
    ),
    (
        "unknown-track",
        "a tracks.trackId that tracksMeta lacks; one failure per track, at its first row",
    ),
    ("missing-track", "a tracksMeta track without rows in tracks"),
    (
        "count-mismatch",
        "a count disagrees with the rows it counts: tracksMeta.numFrames and numDetections, "
        "recordingMeta.numTracks, numCars ... numMotorcycles and numStationaryVehicles, or recordingMeta not having "
        "exactly one row",
    ),
    (
        "frame-range",
        "tracksMeta.initialFrame/finalFrame differ from the track's first/last frame, "
        "or a tracks.frame is not below recordingMeta.numFrames",
    ),
    (
        "time-mismatch",
        "tracks.time differs from frame / frameRate, or recordingMeta.duration from numFrames / frameRate, "
        "by more than 1e-6 s",
    ),
    (
        "column-case",
        "(warning) a column name matches the expected one only when case is ignored; it is read anyway",
    ),
    (
        "schema-version",
        "a table or manifest was written with a newer schema version than this dtdata reads",
    ),
    ("sentinel", "a value that the format reserves for \"none\" appears where a real value is required"),
    ("unknown-neighbour", "a neighbour id (preceding, following, ...) names no vehicle present in that frame"),
    (
        "neighbour-mismatch",
        "vehicle A has B as preceding vehicle but B does not have A as following vehicle in that frame, "
        "or the other way round",
    ),
    ("size-mismatch", "a vehicle's size differs between tracks and tracksMeta, or along its track"),
    (
        "speed-mismatch",
        "a track's stated speed disagrees with the derivative of its positions (median difference over "
        "1 m/s and 10 %): wrong units, columns or frame rate",
    ),
    (
        "lane-mismatch",
        "a row's laneId is not the lane that its centre lies in according to the recording's lane markings",
    ),
    (
        "lane-coverage",
        "a moving vehicle's centre lies outside every lane of the lane markings: the lanes do not cover the road "
        "(a vehicle standing still off the lanes, as a parked car, is not counted)",
    ),
    (
        "unit",
        "(warning) a column's typical value does not fit its unit (vehicle lengths in metres where feet are "
        "expected, or the other way round)",
    ),
    ("implausible-acceleration", "(warning) an acceleration beyond 9 m/s^2 in magnitude"),
    ("implausible-jerk", "(warning) a jerk (change of acceleration) beyond 15 m/s^3 in magnitude"),
    ("overlap", "(warning) two vehicles' footprints overlap in a frame; one failure per pair of tracks"),
)
"""Every reason code a :class:`Failure` can carry, with what it means."""

WARNING_RULES: frozenset[str] = frozenset(
    {"column-case", "unit", "implausible-acceleration", "implausible-jerk", "overlap"}
)
"""Reason codes that are warnings: reported, but a report with only these is ok."""

RULES: tuple[str, ...] = tuple(code for code, _ in RULE_DESCRIPTIONS)
"""Every reason code a :class:`Failure` can carry."""

MAX_ROWS = 100
"""Default number of failing rows listed per (table, column, rule)."""

TIME_TOLERANCE_S = 1e-6
"""Largest accepted difference between time and frame / frameRate, in seconds."""

_DRAFT = "https://json-schema.org/draft/2020-12/schema"
_ARROW_TYPES: dict[str, tuple[str, pa.DataType]] = {
    "int32": ("integer", pa.int32()),
    "int64": ("integer", pa.int64()),
    "float64": ("number", pa.float64()),
    "string": ("string", pa.string()),
    "bool": ("boolean", pa.bool_()),
}
_PROPERTY_KEYS = frozenset(
    {
        "type",
        "description",
        "x-unit",
        "x-arrow",
        "minimum",
        "maximum",
        "exclusiveMinimum",
        "enum",
        "pattern",
        "x-since",
    }
)
_CLASS_COUNTS = (
    ("numCars", "car"),
    ("numVans", "van"),
    ("numTrucks", "truck"),
    ("numBuses", "bus"),
    ("numMotorcycles", "motorcycle"),
)
_ARROW_ERRORS = (
    pa.ArrowInvalid,
    pa.ArrowTypeError,
    pa.ArrowNotImplementedError,
    TypeError,
    ValueError,
)


# --------------------------------------------------------------------------- schema files


@dataclass(frozen=True)
class Column:
    """One column of a table, as defined by its schema file.

    Attributes:
        name: Column name (highD-style camelCase).
        arrow_type: pyarrow type name: int32, int64, float64, string or bool.
        unit: Unit of the values ("m", "m/s", "deg", "px", ...; "" for none).
        nullable: Whether a value may be missing (null).
        minimum: Smallest allowed value, if any.
        maximum: Largest allowed value, if any.
        exclusive_minimum: Values must be greater than this, if set.
        enum: Allowed values of a text column, if restricted.
        description: One sentence on what the value means and how it is measured.
        pattern: Regular expression that a text value must match, if any.
        since: Schema version that added the column (``x-since``); a table
            written with an earlier version may lack it. None: every version has it.

    Example:
        >>> columns("tracks")[0].name, columns("tracks")[0].arrow_type
        ('frame', 'int32')
    """

    name: str
    arrow_type: str
    unit: str
    nullable: bool
    minimum: float | None = None
    maximum: float | None = None
    exclusive_minimum: float | None = None
    enum: tuple[str, ...] | None = None
    description: str = ""
    pattern: str | None = None
    since: str | None = None

    @property
    def kind(self) -> str:
        """The JSON type of the values: integer, number, string or boolean."""
        return _ARROW_TYPES[self.arrow_type][0]

    @property
    def pa_type(self) -> pa.DataType:
        """The pyarrow type of the column."""
        return _ARROW_TYPES[self.arrow_type][1]


def _check_table_name(table: str) -> None:
    if table not in TABLES and table not in EXTRA_TABLES:
        known = ", ".join(TABLES + EXTRA_TABLES)
        raise SchemaError(f"unknown table {table!r}; expected one of: {known}")


def _read_schema_file(table: str) -> tuple[str, str]:
    """Return (text, location) of a schema file, from the package or a checkout."""
    path = schema_file(table)
    return path.read_text(encoding="utf-8"), str(path)


def _check_conventions(schema: dict[str, Any], where: str) -> None:
    """Check the dtdata rules for table schemas that the meta-schema cannot express."""
    for key in ("title", "description", "x-version", "x-primaryKey", "properties", "required"):
        if key not in schema:
            raise SchemaError(f"{where}: missing top-level key {key!r}")
    if schema.get("type") != "object" or schema.get("additionalProperties") is not False:
        raise SchemaError(
            f'{where}: a row schema needs "type": "object" and "additionalProperties": false'
        )
    props = schema["properties"]
    if list(schema["required"]) != list(props):
        raise SchemaError(f"{where}: 'required' must list every property, in table order")
    for key in schema["x-primaryKey"]:
        if key not in props:
            raise SchemaError(f"{where}: primary key column {key!r} is not a property")
    for name, prop in props.items():
        at = f"{where}: property {name!r}"
        unknown = set(prop) - _PROPERTY_KEYS
        if unknown:
            raise SchemaError(
                f"{at}: unsupported keyword(s) {sorted(unknown)}; allowed: {sorted(_PROPERTY_KEYS)}"
            )
        arrow = prop.get("x-arrow")
        if arrow not in _ARROW_TYPES:
            raise SchemaError(f"{at}: x-arrow {arrow!r} is not one of {sorted(_ARROW_TYPES)}")
        types = prop.get("type")
        types = [types] if isinstance(types, str) else list(types or [])
        kinds = [t for t in types if t != "null"]
        if kinds != [_ARROW_TYPES[arrow][0]]:
            raise SchemaError(f"{at}: type {prop.get('type')!r} does not match x-arrow {arrow!r}")
        if not isinstance(prop.get("x-unit"), str) or not prop.get("description"):
            raise SchemaError(f"{at}: needs a text 'x-unit' (\"\" for none) and a 'description'")
        if name in schema["x-primaryKey"] and "null" in types:
            raise SchemaError(f"{at}: a primary key column cannot be nullable")
        since = prop.get("x-since")
        if since is not None and (
            not isinstance(since, str) or parse_version(since) > parse_version(schema["x-version"])
        ):
            raise SchemaError(f"{at}: x-since {since!r} must be a version no newer than x-version {schema['x-version']!r}")


@functools.cache
def _load(table: str) -> dict[str, Any]:
    _check_table_name(table)
    text, where = _read_schema_file(table)
    try:
        schema = json.loads(text)
    except json.JSONDecodeError as exc:
        raise SchemaError(f"{where}: not valid JSON: {exc}") from exc
    try:
        jsonschema.Draft202012Validator.check_schema(schema)
    except jsonschema.exceptions.SchemaError as exc:
        path = "/".join(str(p) for p in exc.absolute_path) or "(top level)"
        raise SchemaError(f"{where}: not a valid JSON Schema at {path}: {exc.message}") from exc
    if schema.get("$schema") != _DRAFT:
        raise SchemaError(f"{where}: '$schema' must be {_DRAFT}")
    _check_conventions(schema, where)
    return schema


def load_schema(table: str) -> dict[str, Any]:
    """Load a table's JSON Schema, checked against the draft 2020-12 meta-schema.

    Args:
        table: One of :data:`TABLES`.

    Returns:
        A fresh copy of the schema (a dict describing one row).

    Raises:
        SchemaError: The table is unknown, or its file is missing or invalid.

    Example:
        >>> load_schema("tracks")["x-primaryKey"]
        ['trackId', 'frame']
    """
    return copy.deepcopy(_load(table))


def parse_version(text: str) -> tuple[int, ...]:
    """``"1.2.0"`` -> ``(1, 2, 0)``; non-numeric parts count as 0.

    Example:
        >>> parse_version("1.10.2") > parse_version("1.9")
        True
    """
    out = []
    for part in str(text).split("."):
        digits = "".join(ch for ch in part if ch.isdigit())
        out.append(int(digits) if digits else 0)
    return tuple(out)


def may_lack(column: Column, version: str | None) -> bool:
    """Whether a table written with schema ``version`` may lack ``column``.

    A column added in a later schema version (``x-since``) may be absent from
    a table of an earlier version, and from one whose version is unknown (a
    DataFrame, a CSV export); every other column must be present.

    Example:
        >>> c = Column("stationary", "bool", "", False, since="1.1.0")
        >>> may_lack(c, "1.0.0"), may_lack(c, None), may_lack(c, "1.1.0")
        (True, True, False)
    """
    if column.since is None:
        return False
    return version is None or parse_version(version) < parse_version(column.since)


def schema_version(table: str) -> str:
    """Return the version of a table's schema (``x-version``).

    Example:
        >>> schema_version("tracks")
        '1.0.0'
    """
    return str(_load(table)["x-version"])


def primary_key(table: str) -> list[str]:
    """Return the primary key columns of a table (``x-primaryKey``).

    Example:
        >>> primary_key("tracksMeta")
        ['trackId']
    """
    return list(_load(table)["x-primaryKey"])


@functools.cache
def _columns(table: str) -> tuple[Column, ...]:
    out = []
    for name, prop in _load(table)["properties"].items():
        types = prop["type"] if isinstance(prop["type"], list) else [prop["type"]]
        enum = prop.get("enum")
        out.append(
            Column(
                name=name,
                arrow_type=prop["x-arrow"],
                unit=prop["x-unit"],
                nullable="null" in types,
                minimum=prop.get("minimum"),
                maximum=prop.get("maximum"),
                exclusive_minimum=prop.get("exclusiveMinimum"),
                enum=tuple(e for e in enum if e is not None) if enum is not None else None,
                description=prop["description"],
                pattern=prop.get("pattern"),
                since=prop.get("x-since"),
            )
        )
    return tuple(out)


def columns(table: str) -> list[Column]:
    """Return the columns of a table, in table order.

    Example:
        >>> [c.name for c in columns("tracksMeta")][:3]
        ['trackId', 'initialFrame', 'finalFrame']
    """
    return list(_columns(table))


@functools.cache
def arrow_schema(table: str) -> pa.Schema:
    """Return the pyarrow schema of a table.

    Each field carries its nullability and ``unit`` and ``description`` in its
    metadata; the schema carries ``dtdata.table`` and ``dtdata.schema_version``.

    Example:
        >>> arrow_schema("tracks").field("speed").metadata[b"unit"]
        b'm/s'
    """
    fields = [
        pa.field(
            c.name,
            c.pa_type,
            nullable=c.nullable,
            metadata={"unit": c.unit, "description": c.description},
        )
        for c in _columns(table)
    ]
    return pa.schema(
        fields, metadata={"dtdata.table": table, "dtdata.schema_version": schema_version(table)}
    )


# --------------------------------------------------------------------------- conversion


def _kind_of(t: pa.DataType) -> str | None:
    """The JSON kind that values of an Arrow type hold (None: all-null column)."""
    if pa.types.is_dictionary(t):
        t = t.value_type
    if pa.types.is_null(t):
        return None
    if pa.types.is_integer(t):
        return "integer"
    if pa.types.is_floating(t) or pa.types.is_decimal(t):
        return "number"
    if pa.types.is_boolean(t):
        return "boolean"
    if pa.types.is_string(t) or pa.types.is_large_string(t) or pa.types.is_string_view(t):
        return "string"
    return "other"


def _accepts(col: Column, t: pa.DataType) -> bool:
    kind = _kind_of(t)
    if kind is None or kind == col.kind:
        return True
    return (col.kind, kind) in {("integer", "number"), ("number", "integer")}


def to_arrow(table: str, df: pd.DataFrame) -> pa.Table:
    """Convert a DataFrame to a table with exactly the schema of ``table``.

    Columns are selected and ordered as in the schema (others are dropped) and
    cast to their Arrow types. NaN, None and pandas NA become null; a float
    column cast to an integer type must hold whole numbers. Ranges and enums
    are not checked here: use :func:`dtdata.validation.engine.validate_table` for that.

    Args:
        table: One of :data:`TABLES`.
        df: The rows; the index is ignored.

    Returns:
        A :class:`pyarrow.Table` with the schema :func:`arrow_schema` gives.

    Raises:
        SchemaError: A column is missing, cannot be cast, or has missing values
            where the schema does not allow them.

    Example:
        >>> df = pd.DataFrame({"trackId": [1], "initialFrame": [0], "finalFrame": [9],
        ...     "numFrames": [10], "class": ["car"], "length": [4.5], "width": [float("nan")],
        ...     "traveledDistance": [12.0], "minSpeed": [1.0], "maxSpeed": [2.0],
        ...     "meanSpeed": [1.5], "numDetections": [10]})
        >>> to_arrow("tracksMeta", df).column("width").null_count
        1
    """
    schema = arrow_schema(table)
    if not isinstance(df, pd.DataFrame):
        raise TypeError(f"to_arrow expects a pandas DataFrame, got {type(df).__name__}")
    names = [str(c) for c in df.columns]
    cols = _columns(table)
    missing = [c.name for c in cols if c.name not in names]
    if missing:
        raise SchemaError(
            f"{table}: missing column(s) {', '.join(missing)}; expected: {', '.join(c.name for c in cols)}"
        )
    extra = [n for n in names if n not in schema.names]
    if extra:
        logger.debug("%s: dropping columns not in the schema: %s", table, ", ".join(extra))
    arrays = []
    for c in cols:
        where = [i for i, n in enumerate(names) if n == c.name]
        if len(where) > 1:
            raise SchemaError(f"{table}.{c.name}: the column appears {len(where)} times")
        series = df.iloc[:, where[0]]
        try:
            arr = pa.array(series, from_pandas=True)
            if not _accepts(c, arr.type):
                raise TypeError(
                    f"{_kind_of(arr.type) or arr.type} values cannot become {c.kind} values"
                )
            arr = arr.cast(c.pa_type)
        except _ARROW_ERRORS as exc:
            raise SchemaError(
                f"{table}.{c.name}: cannot convert {series.dtype} to {c.arrow_type}: {exc}"
            ) from exc
        if not c.nullable and arr.null_count:
            first = int(np.flatnonzero(arr.is_null().to_numpy(zero_copy_only=False))[0])
            raise SchemaError(
                f"{table}.{c.name}: {arr.null_count} missing value(s) (NaN or None), first at row {first}; "
                "the column does not allow missing values"
            )
        arrays.append(arr)
    return pa.Table.from_arrays(arrays, schema=schema)


def _fmt(value: Any) -> str:
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and value.is_integer() and abs(value) < 1e15:
        return str(int(value))
    return repr(value)


def _range_text(c: Column) -> str:
    lo = hi = ""
    if c.exclusive_minimum is not None:
        lo = f"({_fmt(c.exclusive_minimum)}"
    elif c.minimum is not None:
        lo = f"[{_fmt(c.minimum)}"
    if c.maximum is not None:
        hi = f"{_fmt(c.maximum)}]"
    if lo and hi:
        return f"{lo}, {hi}"
    if lo:
        return (">= " if lo[0] == "[" else "> ") + lo[1:]
    if hi:
        return "<= " + hi[:-1]
    return ""


# --------------------------------------------------------------------------- documentation


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def markdown() -> str:
    """Render the column tables of every table as Markdown (the text of docs/tables.md).

    Example:
        >>> markdown().splitlines()[0]
        '# dtdata tables'
    """
    lines = [
        "# dtdata tables",
        "",
        "This page is generated from the JSON Schema files in `schemas/`, the one place where a "
        "column is defined; do not edit it by hand, but edit the schema and regenerate it with "
        "`python -m dtdata.validation.schema --markdown -o docs/tables.md`. Each recording is a folder of "
        "Parquet files, one per table below (`frames` is written by every build and validated "
        "when present). Conventions: SI units; the ground frame is "
        "metric, with x and y on the road plane, right-handed, z up; pixels follow OpenCV (origin "
        "top-left, x right, y down); heading is in degrees counter-clockwise from the ground x "
        "axis, in (-180, 180]; `frame` is 0-based and `time` is in seconds from the recording "
        "start; a missing value is null, never 0 or -1. Ranges use interval notation.",
    ]
    for table in TABLES + EXTRA_TABLES:
        schema = _load(table)
        key = ", ".join(schema["x-primaryKey"])
        lines += [
            "",
            f"## {table}",
            "",
            schema["description"],
            "",
            f"File `{table}.parquet`; schema `schemas/{table}.schema.json`, version "
            f"{schema['x-version']}; primary key ({key}).",
            "",
            "| Column | Type | Unit | Nullable | Range | Meaning |",
            "|---|---|---|---|---|---|",
        ]
        for c in _columns(table):
            if c.enum is not None:
                allowed = "one of " + ", ".join(f"`{e}`" for e in c.enum)
            elif c.pattern is not None:
                allowed = f"matches `{c.pattern}`"
            else:
                allowed = _range_text(c)
            meaning = c.description
            if c.since is not None:
                meaning += f" Added in schema version {c.since}: tables written before may lack the column."
            cells = [
                f"`{c.name}`",
                c.arrow_type,
                c.unit,
                "yes" if c.nullable else "no",
                allowed,
                meaning,
            ]
            lines.append("| " + " | ".join(_cell(x) for x in cells) + " |")
    lines += [
        "",
        "## Validation rules",
        "",
        "`dtdata.validation.engine.validate_path` (and `validate_recording`, `validate_table`) report every "
        "failure with its table, column, 0-based row and one of these reason codes. When one rule "
        f"fails on many rows of a column, the first {MAX_ROWS} rows are listed and the rest counted; "
        "`Report.rows(table, column, rule)` returns every failing row.",
        "",
        "| Rule | Meaning |",
        "|---|---|",
    ]
    lines += [f"| `{code}` | {_cell(meaning)} |" for code, meaning in RULE_DESCRIPTIONS]
    return "\n".join(lines) + "\n"


def main(argv: Iterable[str] | None = None) -> int:
    """Command line: ``python -m dtdata.validation.schema --markdown [-o FILE]``.

    Returns:
        The exit status (0; argument errors exit with 2).

    Example:
        Regenerate the column reference::

            python -m dtdata.validation.schema --markdown -o docs/tables.md
    """
    parser = argparse.ArgumentParser(
        prog="python -m dtdata.validation.schema", description=__doc__.splitlines()[0]
    )
    parser.add_argument(
        "--markdown", action="store_true", help="print the column tables as Markdown"
    )
    parser.add_argument(
        "-o", "--output", type=Path, help="write to this file instead of standard output"
    )
    args = parser.parse_args(None if argv is None else list(argv))
    if not args.markdown:
        parser.error("nothing to do: pass --markdown")
    text = markdown()
    if args.output is not None:
        args.output.write_text(text, encoding="utf-8", newline="\n")
    else:
        sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
