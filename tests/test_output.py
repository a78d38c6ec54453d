"""Output folders: staged writes, atomic swaps, and refusal of foreign folders."""

from __future__ import annotations

from pathlib import Path

import pytest

from dtdata.building.output import MARKER, BuildFolder
from dtdata.errors import UsageError


def test_failed_recording_leaves_the_earlier_one_untouched(tmp_path: Path) -> None:
    out = BuildFolder(tmp_path / "b", "d")
    with out.stage("r1") as st:
        (st / "manifest.json").write_text("{}")
        (st / "tracks.parquet").write_text("v1")
    with pytest.raises(RuntimeError):
        with out.stage("r1") as st:
            (st / "tracks.parquet").write_text("half-written v2")
            raise RuntimeError("disk full")
    assert (tmp_path / "b" / "r1" / "tracks.parquet").read_text() == "v1"
    leftovers = [p.name for p in (tmp_path / "b").iterdir() if p.name.startswith(".staging")]
    assert leftovers == []


def test_successful_stage_replaces_the_recording(tmp_path: Path) -> None:
    out = BuildFolder(tmp_path / "b", "d")
    for v in ("v1", "v2"):
        with out.stage("r1") as st:
            (st / "manifest.json").write_text("{}")
            (st / "tracks.parquet").write_text(v)
    assert (tmp_path / "b" / "r1" / "tracks.parquet").read_text() == "v2"
    assert (tmp_path / "b" / MARKER).is_file()
    assert sorted(p.name for p in (tmp_path / "b").iterdir()) == [MARKER, "r1"]


def test_foreign_recording_folder_is_not_replaced(tmp_path: Path) -> None:
    out = BuildFolder(tmp_path / "b", "d")
    out.ensure()
    (tmp_path / "b" / "r1").mkdir()
    (tmp_path / "b" / "r1" / "notes.txt").write_text("mine")
    with pytest.raises(UsageError, match="not a dtdata recording"):
        with out.stage("r1"):
            pass
    assert (tmp_path / "b" / "r1" / "notes.txt").read_text() == "mine"


def test_output_path_that_is_a_file(tmp_path: Path) -> None:
    (tmp_path / "f").write_text("x")
    with pytest.raises(UsageError, match="is a file"):
        BuildFolder(tmp_path / "f", "d")
