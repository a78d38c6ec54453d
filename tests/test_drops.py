"""`dtdata validate --format ...`: drops checked column by column, across tables and physically."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import pandas as pd
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner

from dtdata.cli import main
from dtdata.formats._common import export_build
from dtdata.formats.highd import HighdExporter
from dtdata.formats.ind import IndExporter
from dtdata.formats.ngsim import NgsimExporter
from dtdata.validation.drops import validate_drop
from tests.conftest import SHARED_DATA
from tests.tables_factory import make_build

HIGHD_FIXTURE = SHARED_DATA / "highd_fixture"


@pytest.fixture(scope="module")
def exports(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("drops")
    build = make_build(root / "build")
    out = {"dtdata": build}
    for fmt in ("highd", "ind", "ngsim"):
        export_build(build, fmt, root / fmt)
        out[fmt] = root / fmt
    return out


def _copy(src: Path, dest: Path) -> Path:
    shutil.copytree(src, dest)
    return dest


def _rules(report) -> dict[str, int]:
    return report.by_rule()


def _cli(*args: str):
    return CliRunner().invoke(main, ["validate", *args])


def test_highd_fixture_truncation_is_reported_not_a_crash(tmp_path: Path) -> None:
    if not HIGHD_FIXTURE.is_dir():
        pytest.skip(f"highD fixture not found at {HIGHD_FIXTURE}")
    res = _cli("--format", "highd", str(HIGHD_FIXTURE), "--json", str(tmp_path / "r.json"))
    assert res.exit_code == 1, res.output
    assert "Traceback" not in res.output
    report = json.loads((tmp_path / "r.json").read_text())
    rules = report["by_rule"]
    # The real header is read: tracks and tracksMeta have every highD column.
    missing = {f["column"] for f in report["failures"] if f["rule"] == "missing-column"}
    assert missing and all(f["table"] == "01_recordingMeta.csv" for f in report["failures"] if f["rule"] == "missing-column")
    assert "numFrames" not in missing and "xVelocity" not in missing
    # Truncation: numFrames and finalFrame disagree with the rows present.
    counts = [f for f in report["failures"] if f["rule"] == "count-mismatch"]
    assert {(f["table"], f["column"], f["row"]) for f in counts} == {
        ("01_tracksMeta.csv", "numFrames", 0), ("01_tracksMeta.csv", "numFrames", 1)
    }  # fmt: skip
    assert "numFrames = 33 but 01_tracks.csv has 2" in counts[0]["message"]
    assert rules["frame-range"] >= 2 and rules["unknown-neighbour"] >= 1
    assert all(f["severity"] == "error" for f in report["failures"])


@pytest.mark.parametrize("fmt", ["dtdata", "highd", "ind", "ngsim"])
def test_export_validate_reimport_round_trip(exports: dict[str, Path], fmt: str) -> None:
    res = _cli("--format", fmt, str(exports[fmt]))
    assert res.exit_code == 0, res.output
    assert "OK" in res.output
    if fmt != "dtdata":
        reader = {"highd": HighdExporter, "ind": IndExporter, "ngsim": NgsimExporter}[fmt]()
        back = reader.read(exports[fmt])[0]
        assert sorted(back.tracksMeta.trackId) == [1, 2, 3, 4]


def test_highd_missing_file_and_column(exports: dict[str, Path], tmp_path: Path) -> None:
    d = _copy(exports["highd"], tmp_path / "hd")
    (d / "01_tracksMeta.csv").unlink()
    tr = pd.read_csv(d / "01_tracks.csv").drop(columns=["xVelocity"])
    tr.to_csv(d / "01_tracks.csv", index=False)
    report = validate_drop(d, "highd")
    found = {(f.table, f.column, f.rule) for f in report.failures}
    assert ("01_tracksMeta.csv", None, "missing-table") in found
    assert ("01_tracks.csv", "xVelocity", "missing-column") in found
    res = _cli("--format", "highd", str(d))
    assert res.exit_code == 1 and "Traceback" not in res.output
    assert "01_tracksMeta.csv - - missing-table" in res.output


def test_non_numeric_cell_names_file_row_and_column(exports: dict[str, Path], tmp_path: Path) -> None:
    d = _copy(exports["highd"], tmp_path / "hd")
    lines = (d / "01_tracks.csv").read_text().splitlines()
    cells = lines[6].split(",")
    cells[2] = "12,5m".replace(",", ";")
    lines[6] = ",".join(cells)
    (d / "01_tracks.csv").write_text("\n".join(lines) + "\n")
    report = validate_drop(d, "highd")
    bad = [f for f in report.failures if f.rule == "type"]
    assert [(f.table, f.column, f.row) for f in bad] == [("01_tracks.csv", "x", 5)]
    assert "'12;5m' (line 7)" in bad[0].message


def test_ngsim_mixed_column_case_is_a_warning(exports: dict[str, Path], tmp_path: Path) -> None:
    d = _copy(exports["ngsim"], tmp_path / "ng")
    path = d / "01_trajectories.csv"
    text = path.read_text()
    path.write_text(text.replace("Vehicle_ID", "Vehicle_Id", 1).replace("v_length", "V_Length", 1))
    report = validate_drop(d, "ngsim")
    warned = {(f.table, f.column) for f in report.failures if f.rule == "column-case"}
    assert warned == {("01_trajectories.csv", "Vehicle_Id"), ("01_trajectories.csv", "V_Length")}
    assert report.ok, report.to_text()
    res = _cli("--format", "ngsim", str(d))
    assert res.exit_code == 0 and "column-case (warning)" in res.output


def test_newer_schema_build_is_a_finding(tmp_path: Path) -> None:
    b = make_build(tmp_path / "b")
    path = b / "rec1" / "tracks.parquet"
    t = pq.read_table(path)
    meta = dict(t.schema.metadata) | {b"dtdata.schema_version": b"2.0.0"}
    pq.write_table(t.replace_schema_metadata(meta), path)
    res = _cli(str(b), "--json", "-")
    assert res.exit_code == 1 and "Traceback" not in res.output
    report = json.loads(res.output)
    (f,) = [f for f in report["failures"] if f["rule"] == "schema-version"]
    assert f["table"] == "rec1/tracks.parquet" and "2.0.0 is newer" in f["message"]


def test_speed_in_wrong_units_is_a_speed_mismatch(exports: dict[str, Path], tmp_path: Path) -> None:
    d = _copy(exports["highd"], tmp_path / "hd")
    tr = pd.read_csv(d / "01_tracks.csv")
    tr.loc[tr.id == 3, "xVelocity"] *= 3.6  # km/h written as m/s
    tr.to_csv(d / "01_tracks.csv", index=False)
    report = validate_drop(d, "highd")
    mism = [f for f in report.failures if f.rule == "speed-mismatch"]
    assert [f.message.split(":")[0] for f in mism] == ["track 3"]
    assert not report.ok


def test_spikes_and_overlaps_are_warnings(exports: dict[str, Path], tmp_path: Path) -> None:
    d = _copy(exports["highd"], tmp_path / "hd")
    tr = pd.read_csv(d / "01_tracks.csv")
    tr.loc[(tr.id == 1) & (tr.frame == 20), "xAcceleration"] = 14.0
    # Vehicle 2 driven into vehicle 1 for its last frames (same lane, 1 m behind its centre).
    on = (tr.id == 2) & (tr.frame >= 45)
    lead = tr[(tr.id == 1) & (tr.frame >= 45)]
    tr.loc[on, "x"] = lead.x.to_numpy() - 1.0
    tr.loc[on, "xVelocity"] = lead.xVelocity.to_numpy()
    tr.to_csv(d / "01_tracks.csv", index=False)
    report = validate_drop(d, "highd")
    rules = _rules(report)
    assert rules.get("implausible-acceleration") == 1
    assert rules.get("implausible-jerk", 0) >= 1
    (ov,) = [f for f in report.failures if f.rule == "overlap"]
    assert "tracks 1 and 2 overlap, first in frame 45" in ov.message
    assert {f.severity for f in report.failures if f.rule in ("overlap", "implausible-jerk")} == {"warning"}


def test_neighbours_and_sentinels_that_disagree(exports: dict[str, Path], tmp_path: Path) -> None:
    d = _copy(exports["highd"], tmp_path / "hd")
    tr = pd.read_csv(d / "01_tracks.csv")
    tr.loc[(tr.id == 1) & (tr.frame == 5), "followingId"] = 0  # 2 still names 1 as preceding
    tr.loc[(tr.id == 3) & (tr.frame == 8), "dhw"] = 12.0  # 3 has no preceding vehicle
    tr.loc[(tr.id == 4) & (tr.frame == 30), "precedingId"] = 9  # no vehicle 9
    tr.to_csv(d / "01_tracks.csv", index=False)
    report = validate_drop(d, "highd")
    got = {(f.column, f.rule) for f in report.failures}
    assert ("precedingId", "neighbour-mismatch") in got
    assert ("dhw", "sentinel") in got
    assert ("precedingId", "unknown-neighbour") in got
    messages = [f.message for f in report.failures if f.rule == "neighbour-mismatch"]
    assert "track 2 frame 5: preceding vehicle 1 has following = none, not 2" in messages
    assert "track 3 frame 30: following vehicle 4 has preceding = 9, not 3" in messages


def test_ind_lifetime_and_counts(exports: dict[str, Path], tmp_path: Path) -> None:
    d = _copy(exports["ind"], tmp_path / "ind")
    tr = pd.read_csv(d / "01_tracks.csv")
    tr.loc[3, "trackLifetime"] = 99
    tr.to_csv(d / "01_tracks.csv", index=False)
    rm = pd.read_csv(d / "01_recordingMeta.csv")
    rm.loc[0, "numTracks"] = 7
    rm.to_csv(d / "01_recordingMeta.csv", index=False)
    report = validate_drop(d, "ind")
    got = {(f.table, f.column, f.row, f.rule) for f in report.failures}
    assert ("01_tracks.csv", "trackLifetime", 3, "frame-range") in got
    assert ("01_recordingMeta.csv", "numTracks", 0, "count-mismatch") in got


def test_dtdata_neighbour_mismatch(tmp_path: Path) -> None:
    b = make_build(tmp_path / "b")
    path = b / "rec1" / "tracks.parquet"
    t = pq.read_table(path).to_pandas()
    t.loc[(t.trackId == 3) & (t.frame == 20), "followingId"] = 1
    from dtdata.validation import schema

    pq.write_table(schema.to_arrow("tracks", t).replace_schema_metadata(pq.read_schema(path).metadata), path)
    report = validate_drop(b, "dtdata")
    assert [f.table for f in report.failures if f.rule == "neighbour-mismatch"] == ["rec1/tracks"] * 2


def test_unknown_format_and_empty_folder(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="unknown format"):
        validate_drop(tmp_path, "visdrone")
    res = _cli("--format", "ngsim", str(tmp_path))
    assert res.exit_code == 1 and "missing-table" in res.output


def test_unreadable_parquet_is_a_finding(tmp_path: Path) -> None:
    b = make_build(tmp_path / "b")
    (b / "rec1" / "tracksMeta.parquet").write_bytes(b"not parquet")
    report = validate_drop(b, "dtdata")
    assert ("rec1/tracksMeta", "unreadable") in {(f.table, f.rule) for f in report.failures}


def test_every_reason_code_is_documented_with_its_severity() -> None:
    from dtdata.validation.schema import RULES, WARNING_RULES
    from tests.conftest import REPO

    text = (REPO / "docs" / "validation.md").read_text(encoding="utf-8")
    for rule in RULES:
        severity = "warning" if rule in WARNING_RULES else "error"
        assert f"| `{rule}` | {severity} |" in text, rule


def test_headerless_ngsim_text_is_read(exports: dict[str, Path], tmp_path: Path) -> None:
    """The original NGSIM .txt files: 18 whitespace-separated columns, no header."""
    lines = (exports["ngsim"] / "01_trajectories.csv").read_text().splitlines()[1:]
    d = tmp_path / "txt"
    d.mkdir()
    lines[2] = lines[2].replace(",", ",x", 1)  # a broken Frame_ID on data line 3
    (d / "trajectories-0750am-0805am.txt").write_text("\n".join(" ".join(r.split(",")) for r in lines) + "\n")
    report = validate_drop(d, "ngsim")
    bad = [f for f in report.failures if f.rule == "type"]
    assert [(f.table, f.column, f.row) for f in bad] == [("trajectories-0750am-0805am.txt", "Frame_ID", 2)]
    assert "(line 3)" in bad[0].message


def test_lanes_that_do_not_cover_the_road(tmp_path: Path) -> None:
    if not HIGHD_FIXTURE.is_dir():
        pytest.skip(f"highD fixture not found at {HIGHD_FIXTURE}")
    d = _copy(HIGHD_FIXTURE / "highD-dataset-v1.0" / "data", tmp_path / "hd")
    for p in d.iterdir():
        p.chmod(0o644)
    tr = pd.read_csv(d / "01_tracks.csv")
    tr.loc[0, "laneId"] = 6  # its centre (y = 22.74 m) is in lane 5
    tr.loc[tr.id == 2, "y"] = 17.5  # between the upper and lower carriageways
    tr.to_csv(d / "01_tracks.csv", index=False)
    report = validate_drop(d, "highd")
    got = [(f.column, f.row, f.rule) for f in report.failures if f.rule.startswith("lane")]
    assert ("laneId", 0, "lane-mismatch") in got and ("y", 2, "lane-coverage") in got
    assert "lies in lane 5" in next(f.message for f in report.failures if f.rule == "lane-mismatch")


def test_strict_fails_on_warnings(exports: dict[str, Path], tmp_path: Path) -> None:
    d = _copy(exports["highd"], tmp_path / "hd")
    tr = pd.read_csv(d / "01_tracks.csv")
    tr.loc[(tr.id == 1) & (tr.frame == 20), "xAcceleration"] = 14.0
    tr.to_csv(d / "01_tracks.csv", index=False)
    assert _cli("--format", "highd", str(d)).exit_code == 0
    res = _cli("--format", "highd", "--strict", str(d))
    assert res.exit_code == 1 and "implausible-acceleration (warning)" in res.output


def test_dtdata_csv_export_with_a_non_numeric_cell(tmp_path: Path) -> None:
    b = make_build(tmp_path / "b")
    d = tmp_path / "csv"
    export_build(b, "csv", d)
    assert validate_drop(d, "dtdata").ok
    path = d / "rec1" / "tracks.csv"
    lines = path.read_text().splitlines()
    cells = lines[4].split(",")
    cells[3] = "43.o"  # xCenter of data row 3
    lines[4] = ",".join(cells)
    path.write_text("\n".join(lines) + "\n")
    report = validate_drop(d, "dtdata")
    assert [(f.table, f.column, f.row, f.rule) for f in report.failures] == [("rec1/tracks", "xCenter", 3, "type")]
    assert "'43.o'" in report.failures[0].message


def test_ngsim_25_column_layout_with_blank_zones(exports: dict[str, Path], tmp_path: Path) -> None:
    df = pd.read_csv(exports["ngsim"] / "01_trajectories.csv")
    for name in ("O_Zone", "D_Zone", "Int_ID", "Section_ID", "Direction", "Movement"):
        df.insert(14, name, "")
    df["Location"] = "us-101"
    d = tmp_path / "ng"
    d.mkdir()
    df.to_csv(d / "trajectories-0750am-0805am.csv", index=False)
    report = validate_drop(d, "ngsim")
    assert report.count == 0, report.to_text()
    assert len(NgsimExporter().read(d)[0].tracksMeta) == 4


def _is_finite_number(text: str) -> bool:
    try:
        return math.isfinite(float(text))
    except ValueError:
        return False


def test_random_damage_is_always_a_report_never_a_traceback(exports: dict[str, Path], tmp_path: Path) -> None:
    """Cells, columns, headers and files broken at random: every run ends in a report
    that names the damage where the damage is certain to be an error, and a count
    that adds up."""
    import random

    exports = dict(exports)
    exports["csv"] = tmp_path / "csv"
    export_build(exports["dtdata"], "csv", exports["csv"])
    rng = random.Random(7)
    junk = ["abc", "", "1e400", "-1", "nan", "inf", "-inf", "1.5", "999999999999", " ", "True"]
    # No column of any layout holds text or a non-finite number where a number was.
    never_a_number = {"abc", "True", "1e400", "inf", "-inf"}
    for it in range(30):
        fmt = rng.choice(["highd", "ind", "ngsim", "csv"])
        d = _copy(exports[fmt], tmp_path / f"m{it}")
        path = rng.choice(sorted(d.rglob("*.csv")))
        rel = path.relative_to(d).as_posix()
        table = rel.removesuffix(".csv") if fmt == "csv" else rel  # dtdata names tables, drops name files
        lines = path.read_text().splitlines()
        header = lines[0].split(",")
        op = rng.random()
        if op < 0.6:
            i = rng.randrange(1, len(lines))
            cells = lines[i].split(",")
            k = rng.randrange(len(cells))
            value = rng.choice(junk)
            # Data line i is row i - 1; a table whose column is text throughout is named as a whole.
            expect = {(table, header[k], i - 1, "type"), (table, header[k], None, "type")}
            expect = expect if value in never_a_number and _is_finite_number(cells[k]) else None
            cells[k] = value
            lines[i] = ",".join(cells)
        elif op < 0.75:
            j = rng.randrange(len(header))
            expect = {(table, header[j], None, "missing-column")}
            lines = [",".join(c for k, c in enumerate(row.split(",")) if k != j) for row in lines]
        elif op < 0.85:
            cells = list(header)
            k = rng.randrange(len(cells))
            cells[k] = cells[0]  # a repeated column name: the column it replaced is missing
            expect = {(table, header[k], None, "missing-column")} if k else set()
            lines[0] = ",".join(cells)
        else:
            lines = lines[: rng.randrange(1, len(lines) + 1)]
            lines[-1] = lines[-1][: len(lines[-1]) // 2]  # cut mid-line
            expect = "error"
        path.write_text("\n".join(lines) + "\n")
        report = validate_drop(d, "dtdata" if fmt == "csv" else fmt)
        found = {(f.table, f.column, f.row, f.rule) for f in report.failures}
        where = f"damage {it} in {fmt}/{rel}: {report.to_text()}"
        if expect == "error":
            assert not report.ok and any(f.table == table and f.severity == "error" for f in report.failures), where
        elif expect == set():
            assert report.count == 0, where  # the first column renamed to its own name: nothing broken
        elif expect is not None:
            assert expect & found and not report.ok, where
        # Every finding names a file of the drop, and the counts add up.
        files = {p.relative_to(d).as_posix() for p in d.rglob("*.csv")}
        assert {f.table for f in report.failures} <= files | {f.removesuffix(".csv") for f in files}, where
        summary = json.loads(json.dumps(report.to_dict()))
        assert summary["count"] == sum(summary["by_rule"].values()) == len(summary["failures"]) + sum(
            o["count"] for o in summary["omitted"]
        )
        assert summary["ok"] == (summary["errors"] == 0) == report.ok


def test_lengths_in_metres_where_feet_are_expected(exports: dict[str, Path], tmp_path: Path) -> None:
    d = _copy(exports["ngsim"], tmp_path / "ng")
    path = d / "01_trajectories.csv"
    df = pd.read_csv(path)
    df["v_length"] *= 0.3048  # metres written into a feet column
    df.to_csv(path, index=False)
    report = validate_drop(d, "ngsim")
    (f,) = [f for f in report.failures if f.rule == "unit"]
    assert f.table == "01_trajectories.csv" and f.column == "v_length" and "it fits m" in f.message
    assert f.severity == "warning"
