"""Progress bars with frames per second on the CLI; `-q` turns them off."""

from __future__ import annotations

import time
from pathlib import Path

from click.testing import CliRunner

from dtdata.cli import main
from dtdata.commands._common import ProgressPrinter, progress_line


def test_progress_line_shows_bar_rate_and_time_left() -> None:
    line = progress_line("f1", "render", 30, 120, 2.0, width=8)
    assert line == "f1: render [##------]  30/120 frames, 15.0 frames/s, 6 s left"
    assert progress_line("f1", "render", 5, 0, 1.0) == "f1: render 5 frames, 5.0 frames/s"


def test_printer_times_each_stage_from_the_end_of_the_one_before(capsys) -> None:
    p = ProgressPrinter(True)
    p("f1", "register", 10, 10)
    time.sleep(0.05)
    p("f1", "detect", 10, 10)
    err = capsys.readouterr().err.splitlines()
    assert err[0].startswith("f1: register [") and err[1].startswith("f1: detect [")
    rate = float(err[1].split(", ")[1].split()[0])
    assert 0 < rate < 10 / 0.04  # about 10 frames in 0.05 s, not 10 frames in no time
    quiet = ProgressPrinter(False)
    quiet("f1", "register", 10, 10)
    assert capsys.readouterr().err == ""


def test_render_shows_progress_unless_quiet(small_build: Path, tmp_path: Path) -> None:
    args = ["render", str(small_build / "b"), "--out", str(tmp_path / "b.mp4"), "--end", "1"]
    loud = CliRunner().invoke(main, args)
    assert loud.exit_code == 0, loud.output
    assert "b: render [########################] 30/30 frames," in loud.output and "frames/s" in loud.output
    quiet = CliRunner().invoke(main, ["-q", *args])
    assert quiet.exit_code == 0 and quiet.output == ""
