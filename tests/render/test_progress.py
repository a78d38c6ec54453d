"""Progress bars with frames per second on the CLI; `-q` turns them off."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

from click.testing import CliRunner

from dtdata.cli import main
from dtdata.commands._common import ProgressPrinter, progress_line


def test_progress_line_shows_bar_rate_and_time_left() -> None:
    line = progress_line("f1", "render", 30, 120, 2.0, width=8)
    assert line == "f1: render [##------]  30/120 frames, 15.0 frames/s, 6 s left"
    assert progress_line("f1", "render", 5, 0, 1.0) == "f1: render 5 frames, 5.0 frames/s"


def test_printer_times_each_stage_from_the_end_of_the_one_before(capsys, monkeypatch) -> None:
    # A clock the test moves by hand: the rates below follow from it exactly, however
    # busy the machine is.
    import dtdata.commands._common as common

    now = [100.0]
    monkeypatch.setattr(common, "time", SimpleNamespace(perf_counter=lambda: now[0]))
    p = ProgressPrinter(True)  # the command starts at t = 100 s
    now[0] = 102.0
    p("f1", "register", 10, 10)  # 10 frames in the 2 s since the start
    now[0] = 103.0
    p("f1", "detect", 5, 10)  # under way, 1 s after the last line: not printed
    now[0] = 106.0
    p("f1", "detect", 10, 10)
    err = capsys.readouterr().err.splitlines()
    # detect is timed from the end of register (t = 102 s): 10 frames in 4 s. Timed
    # from the start of the command it would say 1.7, from its own first call 3.3.
    assert err == [
        "f1: register [########################] 10/10 frames, 5.0 frames/s",
        "f1: detect [########################] 10/10 frames, 2.5 frames/s",
    ]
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
