"""Builds of several flights: parallel equals serial, resumable, up-to-date flights skipped, Ray."""

from __future__ import annotations

import importlib.util
import shutil
from pathlib import Path

import pytest

import dtdata
from dtdata.building.executor import run_tasks
from dtdata.errors import UsageError
from tests.conftest import write_recipe

TABLES = ("tracks", "tracksMeta", "recordingMeta")


def _synth(seed: int) -> dict:
    return {"altitude": 50, "view": "top-down", "resolution": "640x360", "seconds": 2, "density": "moderate", "seed": seed}


def _recipe(root: Path, out: str, smoothing: dict | None = None) -> Path:
    data = {
        "dataset": {"name": "multi", "output": out},
        "flights": [{"id": f"f{i}", "synthetic": _synth(i)} for i in (1, 2)],
    }
    if smoothing:
        data["defaults"] = {"smoothing": smoothing}
    return write_recipe(root, data, f"{out}.yaml")


def _table_bytes(folder: Path) -> dict[str, bytes]:
    return {f"{r}/{t}": (folder / r / f"{t}.parquet").read_bytes() for r in ("f1", "f2") for t in TABLES}


@pytest.fixture(scope="module")
def serial(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("multi")
    res = dtdata.build(_recipe(root, "serial"), jobs=1)
    assert [r.skipped for r in res.recordings] == [False, False]
    return res.output


def test_parallel_build_writes_the_same_tables_as_a_serial_one(serial: Path, tmp_path: Path) -> None:
    # Renders are shared (not the stage cache) so the comparison is of the processing alone.
    shutil.copytree(serial / ".cache" / "synth", tmp_path / "parallel" / ".cache" / "synth")
    (tmp_path / "parallel" / ".dtdata-build.json").write_text((serial / ".dtdata-build.json").read_text())
    seen: list[tuple[str, str]] = []
    res = dtdata.build(_recipe(tmp_path, "parallel"), jobs=2, progress=lambda f, s, d, t: seen.append((f, s)))
    assert _table_bytes(res.output) == _table_bytes(serial)
    # Progress from the worker processes reaches the caller.
    assert {f for f, _ in seen} == {"f1", "f2"}


def test_rebuild_skips_up_to_date_flights_and_resumes_an_interrupted_build(serial: Path, tmp_path: Path) -> None:
    out = tmp_path / "resume"
    shutil.copytree(serial, out)
    recipe = _recipe(tmp_path, "resume")
    res = dtdata.build(recipe, jobs=1)
    assert [r.skipped for r in res.recordings] == [True, True]
    # A build killed before f2 finished leaves no f2 folder (recordings are staged): only f2 runs.
    shutil.rmtree(out / "f2")
    res = dtdata.build(recipe, jobs=1)
    assert [r.skipped for r in res.recordings] == [True, False]
    assert _table_bytes(out) == _table_bytes(serial)
    res = dtdata.build(recipe, jobs=1, force=True)
    assert [r.skipped for r in res.recordings] == [False, False]


def test_cli_says_what_it_skipped_and_reused(serial: Path, tmp_path: Path) -> None:
    from click.testing import CliRunner

    from dtdata.cli import main

    out = tmp_path / "cli"
    shutil.copytree(serial, out)
    res = CliRunner().invoke(main, ["build", str(_recipe(tmp_path, "cli")), "--jobs", "1"])
    assert res.exit_code == 0, res.output
    assert res.output.count("up to date, skipped") == 2
    res = CliRunner().invoke(main, ["build", str(_recipe(tmp_path, "cli", {"jerk_std": 0.3})), "-j", "1"])
    assert res.exit_code == 0, res.output
    assert res.output.count("tracking reused from the cache") == 2
    res = CliRunner().invoke(main, ["build", str(_recipe(tmp_path, "cli")), "--address", "x:1"])
    assert res.exit_code != 0 and "--address needs --executor ray" in res.output


def test_changed_smoothing_rebuilds_the_flights(serial: Path, tmp_path: Path) -> None:
    out = tmp_path / "smooth"
    shutil.copytree(serial, out)
    res = dtdata.build(_recipe(tmp_path, "smooth", {"method": "moving-average"}), jobs=1)
    assert [r.skipped for r in res.recordings] == [False, False]
    # Only kinematics and later stages ran again.
    assert [r.reused for r in res.recordings] == [("tracking",), ("tracking",)]
    assert "register" not in res.recordings[0].timings
    assert (out / "f1" / "tracks.parquet").read_bytes() != (serial / "f1" / "tracks.parquet").read_bytes()


def _twice(x: int, progress=None) -> int:  # noqa: ANN001
    if x < 0:
        raise UsageError(f"negative input {x}")
    return 2 * x


def test_a_failing_task_does_not_stop_the_others() -> None:
    out = run_tasks(_twice, [("a", (1,)), ("b", (-1,)), ("c", (3,))], jobs=1)
    assert [(fid, res) for fid, res, _ in out] == [("a", 2), ("b", None), ("c", 6)]
    assert "negative input -1" in str(out[1][2])


def test_unknown_executor_is_named() -> None:
    with pytest.raises(UsageError, match="unknown 'spark'; available: local, ray"):
        run_tasks(_twice, [("a", (1,))], jobs=1, executor="spark")


@pytest.mark.skipif(importlib.util.find_spec("ray") is None, reason="ray is not installed (pip install 'dtdata[ray]')")
def test_ray_executor_builds_the_same_tables(serial: Path, tmp_path: Path) -> None:
    shutil.copytree(serial / ".cache" / "synth", tmp_path / "ray" / ".cache" / "synth")
    (tmp_path / "ray" / ".dtdata-build.json").write_text((serial / ".dtdata-build.json").read_text())
    res = dtdata.build(_recipe(tmp_path, "ray"), jobs=2, executor="ray")
    assert _table_bytes(res.output) == _table_bytes(serial)


def test_build_is_one_partitioned_parquet_dataset_per_table(serial: Path) -> None:
    import pandas as pd
    import pyarrow.dataset as ds

    per_rec = {r: pd.read_parquet(serial / r / "tracks.parquet") for r in ("f1", "f2")}
    whole = pd.read_parquet(serial / "_dataset" / "tracks")
    assert len(whole) == sum(len(t) for t in per_rec.values())
    assert set(whole["recording"].astype(str)) == {"f1", "f2"}
    f2 = whole[whole["recording"].astype(str) == "f2"].drop(columns="recording").reset_index(drop=True)
    pd.testing.assert_frame_equal(f2, per_rec["f2"])
    meta = ds.dataset(serial / "_dataset" / "recordingMeta", partitioning="hive").to_table()
    assert sorted(meta.column("recordingId").to_pylist()) == ["f1", "f2"]
    # The view is not mistaken for a recording.
    assert sorted(set(dtdata.load(serial).tracks["recordingId"])) == ["f1", "f2"]


@pytest.mark.skipif(importlib.util.find_spec("ray") is None, reason="ray is not installed (pip install 'dtdata[ray]')")
def test_a_ray_address_that_does_not_answer_is_named() -> None:
    from dtdata.errors import InputError

    with pytest.raises(InputError, match=r"no Ray cluster answers at 127.0.0.1:1"):
        run_tasks(_twice, [("a", (1,))], jobs=1, executor="ray", address="127.0.0.1:1")


def test_a_full_disk_names_the_flight_and_keeps_finished_recordings(
    serial: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import errno

    import pyarrow.parquet as pq

    from dtdata import pipeline
    from dtdata.errors import OutputError

    out = tmp_path / "full"
    shutil.copytree(serial, out)
    before = _table_bytes(out)
    real = pq.write_table

    def write_table(table, where, *args, **kwargs):  # noqa: ANN001, ANN002, ANN003, ANN202
        if ".staging-f2-" in str(where):
            raise OSError(errno.ENOSPC, "No space left on device", str(where))
        return real(table, where, *args, **kwargs)

    monkeypatch.setattr(pipeline.pq, "write_table", write_table)
    with pytest.raises(OutputError, match=r"flights\[1\] \(f2\): the disk is full \(.*tracks\.parquet\).*intact"):
        dtdata.build(_recipe(tmp_path, "full"), jobs=1, force=True)
    # f1 was rebuilt (same bytes), f2 keeps its earlier recording, nothing is left half-written.
    assert _table_bytes(out) == before
    assert not [p.name for p in out.iterdir() if p.name.startswith((".staging", ".old"))]


def test_a_recording_of_another_dtdata_version_is_rebuilt_not_skipped(serial: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from dtdata.building.executor import flight_key, recorded_key
    from dtdata.recipe import load_recipe
    from dtdata.resources import synth_version

    recipe = load_recipe(serial.parent / "serial.yaml")
    flight = recipe.flights[0]
    now, renderer = flight_key(recipe, flight, serial / ".cache"), synth_version()
    assert recorded_key(serial / "f1") == now
    # The same recipe under another version: the recorded key no longer matches, so the
    # flight is built again, and its synthetic flight is rendered again.
    monkeypatch.setattr(dtdata, "__version__", "0.1.0")
    assert flight_key(recipe, flight, serial / ".cache") != now and synth_version() != renderer


def test_recordings_of_another_dtdata_version_stay_out_of_the_dataset(
    serial: Path, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    import json

    out = tmp_path / "mixed"
    shutil.copytree(serial, out)
    # A recording left by dtdata 0.1.0 for a flight the recipe no longer names, and a
    # build marker of that version.
    shutil.copytree(out / "f2", out / "gone")
    manifest = json.loads((out / "gone" / "manifest.json").read_text())
    (out / "gone" / "manifest.json").write_text(json.dumps({**manifest, "dtdataVersion": "0.1.0"}))
    marker = json.loads((out / ".dtdata-build.json").read_text())
    (out / ".dtdata-build.json").write_text(json.dumps({**marker, "dtdataVersion": "0.1.0"}))
    with caplog.at_level("WARNING", logger="dtdata.building.output"):
        res = dtdata.build(_recipe(tmp_path, "mixed"), jobs=1)
    assert [r.skipped for r in res.recordings] == [True, True]
    parts = sorted(p.name for p in (out / "_dataset" / "tracks").iterdir())
    assert parts == ["recording=f1", "recording=f2"]
    assert any("gone" in r.getMessage() and "0.1.0" in r.getMessage() for r in caplog.records)
    marker = json.loads((out / ".dtdata-build.json").read_text())
    assert marker["dtdataVersion"] == dtdata.__version__ and marker["createdBy"] == "0.1.0"
