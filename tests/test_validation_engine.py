"""One validation engine: `dtdata.validate()` and `dtdata validate` give the same report."""

from __future__ import annotations

import json
from pathlib import Path

import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner

import dtdata
from dtdata.cli import main
from dtdata.validation import schema
from tests.tables_factory import make_build


def _cli_report(path: Path, *args: str) -> tuple[int, dict]:
    res = CliRunner().invoke(main, ["validate", str(path), *args, "--json", "-"])
    assert "Traceback" not in res.output, res.output
    return res.exit_code, json.loads(res.output)


def _mismatches(report: dict) -> list[tuple[str, str, int]]:
    return [(f["table"], f["column"], f["row"]) for f in report["failures"] if f["rule"] == "neighbour-mismatch"]


def _break_following(build: Path) -> int:
    """Track 3 names track 1 (another lane, ahead of it) as its following vehicle at frame 20; returns that row."""
    path = build / "rec1" / "tracks.parquet"
    t = pq.read_table(path).to_pandas()
    at = (t.trackId == 3) & (t.frame == 20)
    t.loc[at, "followingId"] = 1
    pq.write_table(schema.to_arrow("tracks", t).replace_schema_metadata(pq.read_schema(path).metadata), path)
    return int(t.index[at][0])


@pytest.mark.parametrize("where", ["build", "recording"])
def test_function_and_cli_both_find_a_broken_following_id(tmp_path: Path, where: str) -> None:
    build = make_build(tmp_path / "b")
    path = build if where == "build" else build / "rec1"
    code, clean = _cli_report(path)
    assert code == 0 and clean["ok"] and clean["count"] == 0, clean
    assert dtdata.validate(path).to_dict() == clean

    row = _break_following(build)
    code, broken = _cli_report(path)
    report = dtdata.validate(path)
    table = "rec1/tracks" if where == "build" else "tracks"
    assert code == 1 and not broken["ok"]
    assert _mismatches(broken), broken
    assert {r for _, _, r in _mismatches(broken)} >= {row}
    assert all(t == table for t, _, _ in _mismatches(broken))
    assert not report.ok
    assert _mismatches(report.to_dict()) == _mismatches(broken)
    assert report.to_dict() == broken


@pytest.fixture(scope="module")
def drops(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    from dtdata.formats._common import export_build

    root = tmp_path_factory.mktemp("drops")
    out = {"dtdata": make_build(root / "build")}
    for fmt in ("highd", "ind", "ngsim", "csv"):
        export_build(out["dtdata"], fmt, root / fmt)
        out[fmt] = root / fmt
    return out


@pytest.mark.parametrize("fmt", ["dtdata", "csv", "highd", "ind", "ngsim"])
def test_same_report_for_every_format(drops: dict[str, Path], tmp_path: Path, fmt: str) -> None:
    layout = "dtdata" if fmt == "csv" else fmt
    path = drops[fmt]
    code, clean = _cli_report(path, "--format", layout)
    assert code == 0 and clean == dtdata.validate(path, fmt=layout).to_dict()
    # A missing folder: the same finding from both.
    code, missing = _cli_report(tmp_path, "--format", layout)
    assert code == 1 and missing == dtdata.validate(tmp_path, fmt=layout).to_dict()
    assert missing["by_rule"] == {"missing-table": 1}


def test_unknown_format_is_refused() -> None:
    with pytest.raises(ValueError, match="unknown format 'visdrone'"):
        dtdata.validate(".", fmt="visdrone")


def test_cli_formats_are_the_engines() -> None:
    from dtdata.commands.validate import FORMATS as CLI_FORMATS
    from dtdata.validation.engine import FORMATS

    assert CLI_FORMATS == FORMATS


def test_former_import_paths_still_work() -> None:
    """Code that imported the engine and the drops module before the split keeps working."""
    import dtdata.validation as package
    from dtdata.validation import drops, engine, recording, report, tables

    assert drops.validate_drop is engine.validate_path
    assert {drops.FORMATS, engine.FORMATS} == {("dtdata", "highd", "ind", "ngsim")}
    assert engine.Report is report.Report and engine.Failure is report.Failure
    assert engine.validate_recording is recording.validate_recording is package.validate_recording
    assert engine.validate_table is tables.validate_table is package.validate_table
    assert package.validate_path is engine.validate_path
    assert {"tracks", "tracksMeta", "recordingMeta"} <= set(drops.HIGHD) and drops.Spec("x").kind == "number"
    with pytest.raises(AttributeError):
        package.validate_everything  # noqa: B018


def test_cli_and_function_name_the_files_they_read(drops: dict[str, Path]) -> None:
    build = drops["dtdata"]
    code, report = _cli_report(build)
    files = sorted(str(p.relative_to(build)) for p in build.rglob("*.parquet") if p.parent != build)
    assert code == 0
    assert sorted(str(Path(p).relative_to(build)) for p in report["checked"]) == files
    res = CliRunner().invoke(main, ["validate", str(build)])
    assert res.output.splitlines()[0].startswith(f"checked {build / 'rec1'}: tracks.parquet, tracksMeta.parquet")


def _two_recordings(drops: dict[str, Path], tmp_path: Path) -> Path:
    """The highD drop with a second recording 02 whose tracks file is broken."""
    import shutil

    d = Path(shutil.copytree(drops["highd"], tmp_path / "drop"))
    for name in ("tracks", "tracksMeta", "recordingMeta"):
        shutil.copy2(d / f"01_{name}.csv", d / f"02_{name}.csv")
    (d / "02_tracks.csv").write_text("frame,id\nnot,numbers\n")
    return d


def test_a_highd_file_validates_its_own_recording_only(drops: dict[str, Path], tmp_path: Path) -> None:
    d = _two_recordings(drops, tmp_path)
    one = dtdata.validate(d / "01_tracksMeta.csv", fmt="highd")
    assert one.ok, one.to_text()
    assert [p.name for p in one.checked] == ["01_tracks.csv", "01_tracksMeta.csv", "01_recordingMeta.csv"]
    both = dtdata.validate(d, fmt="highd")
    assert not both.ok and {f.table for f in both.failures} >= {"02_tracks.csv"}
    assert {p.name[:2] for p in both.checked} == {"01", "02"}
    # A file that is no recording's names itself, not a drop elsewhere.
    (d / "notes.txt").write_text("mine")
    other = dtdata.validate(d / "notes.txt", fmt="highd")
    assert other.checked == [] and other.by_rule() == {"missing-table": 1}
    assert "notes.txt: not a recording file" in other.failures[0].message


def test_drops_in_several_folders_below_are_named_with_their_folder(drops: dict[str, Path], tmp_path: Path) -> None:
    import shutil

    for sub in ("a", "b"):
        shutil.copytree(drops["ind"], tmp_path / "release" / sub)
    (tmp_path / "release" / "b" / "01_tracksMeta.csv").unlink()
    report = dtdata.validate(tmp_path / "release", fmt="ind")
    assert {p.parent.name for p in report.checked} == {"a", "b"}
    assert [f.table for f in report.failures if f.rule == "missing-table"] == ["b/01_tracksMeta.csv"]
    assert report.to_text().splitlines()[:2] == [
        f"checked {tmp_path / 'release' / 'a'}: 01_tracks.csv, 01_tracksMeta.csv, 01_recordingMeta.csv",
        f"checked {tmp_path / 'release' / 'b'}: 01_tracks.csv, 01_recordingMeta.csv",
    ]
