"""The command line: help for every command, one-line errors, exit codes."""

from __future__ import annotations

from pathlib import Path

import click
import pytest
from click.testing import CliRunner

from dtdata.cli import main
from tests.conftest import write_recipe


def _commands(group, prefix=(), ctx=None):
    for name in group.list_commands(ctx):
        cmd = group.get_command(ctx, name)
        yield (*prefix, name), cmd
        if isinstance(cmd, click.Group):
            yield from _commands(cmd, (*prefix, name), ctx)


def test_every_command_explains_its_options() -> None:
    runner = CliRunner()
    top = runner.invoke(main, ["--help"])
    assert top.exit_code == 0 and "build" in top.output and "validate" in top.output
    for path, cmd in _commands(main, ctx=None):
        res = runner.invoke(main, [*path, "--help"])
        assert res.exit_code == 0, path
        assert cmd.help and cmd.help.split("\n")[0] in res.output
        for p in cmd.params:
            if getattr(p, "help", None) is None and p.param_type_name == "option" and p.name != "help":
                pytest.fail(f"option {p.name} of {' '.join(path)} has no help text")


def test_recipe_error_is_one_line_with_exit_code_2(tmp_path: Path, video_recipe_dict: dict) -> None:
    video_recipe_dict["flights"][0]["altitude"] = "high"
    path = write_recipe(tmp_path, video_recipe_dict)
    res = CliRunner().invoke(main, ["build", str(path)])
    assert res.exit_code == 2
    lines = res.output.strip().splitlines()
    assert len(lines) == 1 and "flights[0].altitude" in lines[0] and str(path) in lines[0]
    assert not (tmp_path / "out").exists()


def test_missing_video_is_a_data_error_and_writes_nothing(tmp_path: Path, video_recipe_dict: dict) -> None:
    path = write_recipe(tmp_path, video_recipe_dict)
    res = CliRunner().invoke(main, ["build", str(path)])
    assert res.exit_code == 1
    assert "clip.mp4: video file not found" in res.output
    assert not (tmp_path / "out").exists()


def test_unreadable_video(tmp_path: Path, video_recipe_dict: dict) -> None:
    (tmp_path / "clip.mp4").write_bytes(b"this is not a video" * 100)
    path = write_recipe(tmp_path, video_recipe_dict)
    res = CliRunner().invoke(main, ["build", str(path)])
    assert res.exit_code == 1
    assert "clip.mp4" in res.output and "video" in res.output


def test_foreign_output_folder_is_refused(tmp_path: Path, video_recipe_dict: dict) -> None:
    out = tmp_path / "out"
    out.mkdir()
    (out / "thesis.docx").write_text("precious")
    path = write_recipe(tmp_path, video_recipe_dict)
    res = CliRunner().invoke(main, ["build", str(path)])
    assert res.exit_code == 2
    assert "did not write" in res.output and "thesis.docx" in res.output
    assert (out / "thesis.docx").read_text() == "precious"


def test_validate_missing_recording(tmp_path: Path) -> None:
    res = CliRunner().invoke(main, ["validate", str(tmp_path)])
    assert res.exit_code == 1
    assert "missing-table" in res.output


def test_synth_rejects_bad_resolution(tmp_path: Path) -> None:
    res = CliRunner().invoke(main, ["synth", "--resolution", "big", "--out", str(tmp_path / "s")])
    assert res.exit_code == 2 and "--resolution" in res.output
