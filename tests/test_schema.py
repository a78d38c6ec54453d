"""Tests of dtdata.validation.schema: schema files, Arrow conversion, validation and generated docs."""

from __future__ import annotations

import json
from pathlib import Path

import jsonschema
import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from dtdata.errors import SchemaError
from dtdata.validation import engine as validate
from dtdata.validation import schema

REPO = Path(__file__).resolve().parent.parent
FRAME_RATE = 10.0
NUM_FRAMES = 12


def make_recording() -> dict[str, pd.DataFrame]:
    """A consistent recording: track 1 (car, frames 0-9), track 2 (truck, frames 3-8).

    Track 2 is interpolated at frame 5 (no box there).
    """
    spans = {1: (np.arange(0, 10), "car", 10.0), 2: (np.arange(3, 9), "truck", -8.0)}
    parts = []
    for track_id, (frames, _, vx) in spans.items():
        n = frames.size
        part = pd.DataFrame(
            {
                "frame": frames,
                "time": frames / FRAME_RATE,
                "trackId": track_id,
                "xCenter": 5.0 + vx * frames / FRAME_RATE,
                "yCenter": 3.5 * track_id,
                "xVelocity": vx,
                "yVelocity": 0.0,
                "xAcceleration": 0.0,
                "yAcceleration": 0.0,
                "speed": abs(vx),
                "heading": 0.0 if vx > 0 else 180.0,
                "bboxLeft": 100.0 + 20 * frames,
                "bboxTop": 50.0 * track_id,
                "bboxWidth": 40.0,
                "bboxHeight": 18.0,
                "uRef": 120.0 + 20 * frames,
                "vRef": 50.0 * track_id + 9,
                "interpolated": np.zeros(n, dtype=bool),
            }
        )
        parts.append(part)
    tracks = pd.concat(parts, ignore_index=True)
    gap = (tracks["trackId"] == 2) & (tracks["frame"] == 5)
    tracks.loc[gap, ["bboxLeft", "bboxTop", "bboxWidth", "bboxHeight"]] = np.nan
    tracks.loc[gap, "interpolated"] = True
    groups = tracks.groupby("trackId")
    meta = pd.DataFrame(
        {
            "trackId": [1, 2],
            "initialFrame": groups["frame"].min().to_numpy(),
            "finalFrame": groups["frame"].max().to_numpy(),
            "numFrames": groups.size().to_numpy(),
            "class": [spans[1][1], spans[2][1]],
            "length": [4.5, np.nan],
            "width": [1.8, 2.5],
            "traveledDistance": [9.0, 4.0],
            "minSpeed": groups["speed"].min().to_numpy(),
            "maxSpeed": groups["speed"].max().to_numpy(),
            "meanSpeed": groups["speed"].mean().to_numpy(),
            "numDetections": (~tracks["interpolated"]).groupby(tracks["trackId"]).sum().to_numpy(),
        }
    )
    recording = pd.DataFrame(
        {
            "recordingId": ["demo01"],
            "datasetName": ["demo"],
            "locationId": [None],
            "frameRate": [FRAME_RATE],
            "speedLimit": [13.9],
            "date": ["2024-05-01"],
            "startTime": ["08:30"],
            "duration": [NUM_FRAMES / FRAME_RATE],
            "numFrames": [NUM_FRAMES],
            "numTracks": [2],
            "numCars": [1],
            "numVans": [0],
            "numTrucks": [1],
            "numBuses": [0],
            "numMotorcycles": [0],
            "totalDrivenDistance": [13.0],
            "totalDrivenTime": [1.6],
            "altitude": [120.0],
            "view": ["top-down"],
            "frameWidth": [3840],
            "frameHeight": [2160],
            "numGcps": [6],
            "gcpRmse": [0.05],
            "videoStart": [0.0],
            "dtdataVersion": ["0.1.0"],
        }
    )
    tables = {"tracks": tracks, "tracksMeta": meta, "recordingMeta": recording}
    # Columns this fixture does not set: null where allowed, else False / 0.
    for name, df in tables.items():
        for col in schema.columns(name):
            if col.name not in df:
                fill = None if col.nullable else (False if col.arrow_type == "bool" else 0)
                df[col.name] = pd.Series([fill] * len(df), dtype=object if fill is None else None)
        tables[name] = df[[c.name for c in schema.columns(name)]]
    return tables


def write_recording(folder: Path, tables: dict[str, pd.DataFrame], strict: bool = True) -> Path:
    """Write the tables as Parquet; ``strict=False`` skips to_arrow so any corruption lands."""
    folder.mkdir(parents=True, exist_ok=True)
    for name, df in tables.items():
        arrow = (
            schema.to_arrow(name, df) if strict else pa.Table.from_pandas(df, preserve_index=False)
        )
        pq.write_table(arrow, folder / f"{name}.parquet")
    return folder


def keyed(report: validate.Report) -> set[tuple[str, str | None, int | None, str]]:
    return {(f.table, f.column, f.row, f.rule) for f in report.failures}


def json_rows(df: pd.DataFrame) -> list[dict]:
    return json.loads(df.to_json(orient="records"))


# --------------------------------------------------------------------------- schema files


@pytest.mark.parametrize("table", schema.TABLES)
def test_schema_files_pass_the_meta_schema(table: str) -> None:
    raw = json.loads((REPO / "schemas" / f"{table}.schema.json").read_text(encoding="utf-8"))
    jsonschema.Draft202012Validator.check_schema(raw)
    # tracksMeta.stationary and recordingMeta.numStationaryVehicles came with 1.1.0.
    expected = {"tracks": "1.0.0", "tracksMeta": "1.1.0", "recordingMeta": "1.1.0"}[table]
    assert raw["x-version"] == schema.schema_version(table) == expected
    assert raw["required"] == list(raw["properties"]) == [c.name for c in schema.columns(table)]
    assert raw["additionalProperties"] is False
    assert schema.load_schema(table) == raw


def test_load_schema_returns_a_copy_and_rejects_unknown_tables() -> None:
    schema.load_schema("tracks")["properties"].clear()
    assert "speed" in schema.load_schema("tracks")["properties"]
    with pytest.raises(SchemaError, match="unknown table 'trajectories'"):
        schema.load_schema("trajectories")


@pytest.mark.parametrize("table", schema.TABLES)
def test_arrow_schema_carries_units_and_nullability(table: str) -> None:
    raw = schema.load_schema(table)
    arrow = schema.arrow_schema(table)
    assert arrow.names == list(raw["properties"])
    assert arrow.metadata == {
        b"dtdata.table": table.encode(),
        b"dtdata.schema_version": raw["x-version"].encode(),
    }
    for name, prop in raw["properties"].items():
        field = arrow.field(name)
        types = prop["type"] if isinstance(prop["type"], list) else [prop["type"]]
        assert field.nullable == ("null" in types), name
        assert field.metadata[b"unit"].decode() == prop["x-unit"]
        assert field.metadata[b"description"].decode() == prop["description"]
        assert str(field.type) == {"float64": "double", "bool": "bool"}.get(
            prop["x-arrow"], prop["x-arrow"]
        )


def test_units_and_ranges_of_key_columns() -> None:
    cols = {c.name: c for c in schema.columns("tracks")}
    assert cols["xAcceleration"].unit == "m/s^2"
    assert cols["heading"].unit == "deg"
    assert (cols["heading"].exclusive_minimum, cols["heading"].maximum) == (-180, 180)
    assert cols["bboxLeft"].nullable and not cols["xCenter"].nullable
    meta = {c.name: c for c in schema.columns("tracksMeta")}
    assert meta["class"].enum == (
        "car",
        "van",
        "truck",
        "bus",
        "motorcycle",
        "bicycle",
        "person",
        "unknown",
    )


def test_docs_tables_md_is_the_generated_markdown() -> None:
    docs = (REPO / "docs" / "tables.md").read_text(encoding="utf-8")
    assert docs == schema.markdown(), (
        "docs/tables.md is stale: run python -m dtdata.validation.schema --markdown -o docs/tables.md"
    )


def test_main_writes_markdown(tmp_path: Path) -> None:
    out = tmp_path / "tables.md"
    assert schema.main(["--markdown", "-o", str(out)]) == 0
    text = out.read_text(encoding="utf-8")
    assert "| `heading` | float64 | deg | no | (-180, 180] |" in text
    assert "## recordingMeta" in text


# --------------------------------------------------------------------------- to_arrow


def test_to_arrow_orders_columns_and_turns_nan_into_null() -> None:
    tracks = make_recording()["tracks"]
    shuffled = tracks[list(reversed(tracks.columns))].assign(note="dropped")
    table = schema.to_arrow("tracks", shuffled)
    assert table.schema.equals(schema.arrow_schema("tracks"), check_metadata=True)
    assert table.column("bboxLeft").null_count == 1
    assert table.column("frame").to_pylist() == tracks["frame"].tolist()


def test_to_arrow_names_missing_column_and_bad_cast() -> None:
    tracks = make_recording()["tracks"]
    with pytest.raises(SchemaError, match=r"tracks: missing column\(s\) speed"):
        schema.to_arrow("tracks", tracks.drop(columns="speed"))
    with pytest.raises(SchemaError, match=r"tracks\.speed: cannot convert"):
        schema.to_arrow("tracks", tracks.assign(speed="fast"))
    with pytest.raises(SchemaError, match=r"tracks\.frame: cannot convert"):
        schema.to_arrow("tracks", tracks.assign(frame=tracks["frame"] + 0.5))


def test_to_arrow_refuses_missing_values_in_non_nullable_columns() -> None:
    tracks = make_recording()["tracks"]
    tracks.loc[4, "xCenter"] = np.nan
    with pytest.raises(SchemaError, match=r"tracks\.xCenter: 1 missing value.*first at row 4"):
        schema.to_arrow("tracks", tracks)


# --------------------------------------------------------------------------- validate_table


def test_validate_table_accepts_dataframes_and_arrow_tables() -> None:
    for name, df in make_recording().items():
        assert validate.validate_table(name, df).ok, name
        assert validate.validate_table(name, schema.to_arrow(name, df)).ok, name


def test_validate_table_reports_types_and_ranges() -> None:
    tracks = make_recording()["tracks"]
    tracks["frame"] = tracks["frame"].astype(float)
    tracks.loc[2, "frame"] = 2.5
    tracks.loc[3, "heading"] = -180.0
    tracks.loc[5, "xCenter"] = np.inf
    tracks["interpolated"] = tracks["interpolated"].astype(int)
    report = validate.validate_table("tracks", tracks)
    assert keyed(report) == {
        ("tracks", "frame", 2, "type"),
        ("tracks", "heading", 3, "minimum"),
        ("tracks", "xCenter", 5, "type"),
        ("tracks", "interpolated", None, "type"),
    }


def test_many_failures_are_capped_but_every_row_is_kept() -> None:
    tracks = make_recording()["tracks"]
    tracks["speed"] = -1.0
    report = validate.validate_table("tracks", tracks, max_rows=3)
    listed = [f for f in report.failures if f.rule == "minimum"]
    assert [f.row for f in listed] == [0, 1, 2]
    assert report.omitted == {("tracks", "speed", "minimum"): len(tracks) - 3}
    assert report.by_rule() == {"minimum": len(tracks)}
    assert report.rows("tracks", "speed", "minimum").tolist() == list(range(len(tracks)))
    text = report.to_text()
    assert "tracks speed 0 minimum: speed = -1 is below the minimum 0" in text
    assert f"{len(tracks) - 3} more row(s) not listed" in text
    assert json.loads(json.dumps(report.to_dict()))["count"] == len(tracks)


# --------------------------------------------------------------------------- recordings


def test_valid_recording_validates_ok(tmp_path: Path) -> None:
    folder = write_recording(tmp_path / "demo01", make_recording())
    report = validate.validate_recording(folder)
    assert report.ok, report.to_text()
    assert report.to_text() == "OK: no failures"
    assert validate.validate_path(folder).ok
    assert validate.validate_path(folder / "tracks.parquet").ok


CORRUPTIONS = [
    ("tracks", 3, "speed", -2.0, "minimum"),
    ("tracks", 4, "xCenter", np.nan, "null"),
    ("tracks", 4, "time", 0.41, "time-mismatch"),
    ("tracks", 9, "frame", NUM_FRAMES, "frame-range"),
    ("tracksMeta", 1, "class", "tank", "enum"),
    ("tracksMeta", 0, "numFrames", 11, "count-mismatch"),
    ("tracksMeta", 1, "numDetections", 6, "count-mismatch"),
    ("tracksMeta", 1, "initialFrame", 2, "frame-range"),
    ("recordingMeta", 0, "numTracks", 3, "count-mismatch"),
    ("recordingMeta", 0, "duration", 1.1, "time-mismatch"),
    ("recordingMeta", 0, "date", "01.05.2024", "pattern"),
]


@pytest.mark.parametrize(("table", "row", "column", "value", "rule"), CORRUPTIONS)
def test_each_corruption_is_reported(
    tmp_path: Path, table: str, row: int, column: str, value, rule: str
) -> None:
    tables = make_recording()
    tables[table].loc[row, column] = value
    report = validate.validate_recording(write_recording(tmp_path / "rec", tables, strict=False))
    assert (table, column, row, rule) in keyed(report), report.to_text()


def test_duplicate_key_is_reported_at_the_later_row(tmp_path: Path) -> None:
    tables = make_recording()
    tracks = tables["tracks"]
    tables["tracks"] = pd.concat([tracks, tracks.iloc[[2]]], ignore_index=True)
    report = validate.validate_recording(write_recording(tmp_path / "rec", tables))
    dup = [f for f in report.failures if f.rule == "duplicate-key"]
    assert [(f.table, f.column, f.row) for f in dup] == [("tracks", "trackId,frame", len(tracks))]
    assert "first at row 2" in dup[0].message
    assert ("tracksMeta", "numFrames", 0, "count-mismatch") in keyed(report)


def test_missing_and_extra_columns(tmp_path: Path) -> None:
    tables = make_recording()
    tables["tracks"] = tables["tracks"].drop(columns="heading").assign(laneColour="red")
    report = validate.validate_recording(write_recording(tmp_path / "rec", tables, strict=False))
    assert keyed(report) == {
        ("tracks", "heading", None, "missing-column"),
        ("tracks", "laneColour", None, "extra-column"),
    }


def test_track_missing_from_tracks_meta_and_vice_versa(tmp_path: Path) -> None:
    tables = make_recording()
    meta = tables["tracksMeta"]
    extra = meta.iloc[[0]].assign(trackId=3)
    tables["tracksMeta"] = pd.concat([meta.iloc[[0]], extra], ignore_index=True)
    report = validate.validate_recording(write_recording(tmp_path / "rec", tables))
    first_row_of_track_2 = int(np.flatnonzero(tables["tracks"]["trackId"] == 2)[0])
    failures = keyed(report)
    assert ("tracks", "trackId", first_row_of_track_2, "unknown-track") in failures
    assert ("tracksMeta", "trackId", 1, "missing-track") in failures
    assert ("recordingMeta", "numTrucks", 0, "count-mismatch") in failures


def test_missing_and_unreadable_files(tmp_path: Path) -> None:
    tables = make_recording()
    tables["tracks"].loc[0, "speed"] = -1.0
    folder = write_recording(tmp_path / "rec", tables)
    (folder / "tracksMeta.parquet").unlink()
    (folder / "recordingMeta.parquet").write_bytes(b"this is not parquet")
    report = validate.validate_recording(folder)
    assert keyed(report) == {
        ("tracksMeta", None, None, "missing-table"),
        ("recordingMeta", None, None, "unreadable"),
        ("tracks", "speed", 0, "minimum"),
    }


def test_several_failures_are_reported_together(tmp_path: Path) -> None:
    tables = make_recording()
    tracks, meta = tables["tracks"], tables["tracksMeta"]
    tracks.loc[3, "speed"] = -2.0
    tracks.loc[4, "xCenter"] = np.nan
    tracks.loc[6, "time"] = 9.0
    meta.loc[1, "class"] = "tank"
    meta.loc[0, "numFrames"] = 11
    report = validate.validate_recording(write_recording(tmp_path / "rec", tables, strict=False))
    assert {
        ("tracks", "speed", 3, "minimum"),
        ("tracks", "xCenter", 4, "null"),
        ("tracks", "time", 6, "time-mismatch"),
        ("tracksMeta", "class", 1, "enum"),
        ("tracksMeta", "numFrames", 0, "count-mismatch"),
    } <= keyed(report)
    by_rule = report.by_rule()
    assert by_rule["minimum"] == by_rule["null"] == by_rule["enum"] == 1
    assert len(report.to_text().splitlines()) == report.count + 1


def test_validate_path_dataset_folder_prefixes_recordings(tmp_path: Path) -> None:
    good = make_recording()
    bad = make_recording()
    bad["tracks"].loc[3, "speed"] = -2.0
    write_recording(tmp_path / "demo01", bad)
    write_recording(tmp_path / "demo02", good)
    (tmp_path / "plots").mkdir()
    report = validate.validate_path(tmp_path)
    assert keyed(report) == {("demo01/tracks", "speed", 3, "minimum")}
    assert report.rows("demo01/tracks", "speed", "minimum").tolist() == [3]


def test_validate_path_without_recording_says_what_was_expected(tmp_path: Path) -> None:
    report = validate.validate_path(tmp_path)
    assert [(f.table, f.rule) for f in report.failures] == [("recording", "missing-table")]
    assert "tracks.parquet" in report.failures[0].message


# --------------------------------------------------------------------------- JSON Schema vs validator


BAD_ROWS = [
    ("tracks", "speed", -1.0, "minimum"),
    ("tracks", "heading", -180.0, "minimum"),
    ("tracks", "heading", 180.5, "maximum"),
    ("tracks", "frame", 1.5, "type"),
    ("tracks", "trackId", 0, "minimum"),
    ("tracks", "interpolated", 1, "type"),
    ("tracks", "xCenter", None, "null"),
    ("tracks", "xCenter", "12.0", "type"),
    ("tracks", "laneColour", "red", "extra-column"),
    ("tracks", "speed", ..., "missing-column"),
    ("tracksMeta", "class", "tank", "enum"),
    ("tracksMeta", "length", 0.0, "minimum"),
    ("recordingMeta", "date", "2024/05/01", "pattern"),
    ("recordingMeta", "startTime", "25:00", "pattern"),
    ("recordingMeta", "view", "side", "enum"),
    ("recordingMeta", "frameRate", 0.0, "minimum"),
]


@pytest.mark.parametrize("table", schema.TABLES)
def test_valid_rows_pass_json_schema_and_validator(table: str) -> None:
    validator = jsonschema.Draft202012Validator(schema.load_schema(table))
    for row in json_rows(make_recording()[table]):
        validator.validate(row)
        assert validate.validate_table(table, pd.DataFrame([row])).ok


@pytest.mark.parametrize(("table", "column", "value", "rule"), BAD_ROWS)
def test_rows_rejected_by_json_schema_are_rejected_by_validator(
    table: str, column: str, value, rule: str
) -> None:
    row = json_rows(make_recording()[table])[0]
    if value is ...:
        del row[column]
    else:
        row[column] = value
    validator = jsonschema.Draft202012Validator(schema.load_schema(table))
    assert not validator.is_valid(row)
    report = validate.validate_table(table, pd.DataFrame([row]))
    assert rule in {f.rule for f in report.failures if f.column == column}, report.to_text()
