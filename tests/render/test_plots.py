"""`dtdata plot`: every standard figure is drawn, or named as skipped with its reason."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from click.testing import CliRunner

import dtdata.render.plots as plots_mod
from dtdata.cli import main
from dtdata.render.plots import DATASET_PLOTS, RECORDING_PLOTS, plot_recording
from dtdata.render.recording import open_recording


def _png_size(path: Path) -> tuple[int, int]:
    import cv2

    img = cv2.imread(str(path))
    assert img is not None, f"{path} is not a readable picture"
    return img.shape[1], img.shape[0]


def test_plot_draws_every_figure_the_tables_support(small_build: Path, tmp_path: Path) -> None:
    out = tmp_path / "figs"
    res = CliRunner().invoke(main, ["plot", str(small_build), "--out", str(out)])
    assert res.exit_code == 0, res.output
    drawn = sorted(p.name for p in out.glob("*.png"))
    want = [f"{r}_{n}.png" for r in ("a", "b") for n in RECORDING_PLOTS]
    want += [f"dataset_{n}.png" for n in DATASET_PLOTS]
    assert drawn == sorted(want)
    for f in out.glob("*.png"):
        w, h = _png_size(f)
        assert w > 300 and h > 200


def test_plot_names_what_it_skips(small_build: Path, tmp_path: Path) -> None:
    # Without lane ids the lane figure is skipped, with the reason.
    build = tmp_path / "nolanes"
    shutil.copytree(small_build, build)
    path = build / "a" / "tracks.parquet"
    t = pq.read_table(path)
    i = t.schema.get_field_index("laneId")
    t = t.set_column(i, t.schema.field(i), pa.nulls(len(t), pa.int32()))
    pq.write_table(t, path)
    res = CliRunner().invoke(main, ["plot", str(build), "--out", str(tmp_path / "figs")])
    assert res.exit_code == 0, res.output
    assert "skipped a lane-speed: no lane ids" in res.output


def test_speed_figure_marks_the_mean_of_the_table(small_build: Path, tmp_path: Path, monkeypatch) -> None:
    rec = open_recording(small_build / "a")
    seen: list[float] = []
    real = plots_mod._speed

    def spy(r, ax):
        real(r, ax)
        seen.extend(float(line.get_xdata()[0]) for line in ax.get_lines())

    monkeypatch.setitem(RECORDING_PLOTS, "speed", ("Speed distribution", spy))
    plot_recording(rec, tmp_path)
    assert seen and abs(seen[0] - rec.tracks.speed.mean() * 3.6) < 1e-9


def test_lane_figure_is_drawn_when_lanes_exist(small_build: Path, tmp_path: Path) -> None:
    rec = open_recording(small_build / "b")
    t = rec.tracks.copy()
    t["laneId"] = np.where(t.yCenter > 0, 1, 2)
    rec.tracks = t
    got = {p.name: p for p in plot_recording(rec, tmp_path)}
    assert got["lane-speed"].path is not None and got["lane-speed"].path.is_file()


def test_missing_parts_are_named_not_fatal(small_build: Path, tmp_path: Path) -> None:
    build = tmp_path / "build"
    shutil.copytree(small_build, build)
    (build / "a" / "manifest.json").unlink()
    (build / "a" / "frames.parquet").unlink()
    t = pq.read_table(build / "b" / "tracks.parquet")
    pq.write_table(pa.Table.from_batches([], schema=t.schema), build / "b" / "tracks.parquet")
    res = CliRunner().invoke(main, ["plot", str(build)])
    assert res.exit_code == 0, res.output
    assert "skipped a calibration: no calibration residuals" in res.output
    assert "skipped a registration: no per-frame registration" in res.output
    assert "skipped b speed: no vehicles in this recording" in res.output
    assert (build / "plots" / "a_speed.png").is_file()
    assert (build / "plots" / "dataset_speed-by-recording.png").is_file()


def test_plot_of_a_folder_without_recordings_is_an_error(tmp_path: Path) -> None:
    res = CliRunner().invoke(main, ["plot", str(tmp_path)])
    assert res.exit_code == 1 and "holds no recording" in res.output
