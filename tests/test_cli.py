"""The command line: help for every command, one-line errors, exit codes."""

from __future__ import annotations

import logging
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
        # click wraps long lines: compare with runs of white space made one space
        assert cmd.help and " ".join(cmd.help.split("\n")[0].split()) in " ".join(res.output.split())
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


def test_usage_names_dtdata_and_errors_come_first() -> None:
    res = CliRunner().invoke(main, ["validate"])
    assert res.exit_code == 2
    lines = res.output.splitlines()
    assert lines[0] == "Error: Missing argument 'PATH'." and lines[1] == "Try 'dtdata validate --help' for help."
    assert CliRunner().invoke(main, ["--help"]).output.startswith("Usage: dtdata ")


@pytest.mark.parametrize(("typed", "meant"), [("biuld", "build"), ("valdate", "validate"), ("reprot", "report")])
def test_a_mistyped_command_gets_a_suggestion(typed: str, meant: str) -> None:
    res = CliRunner().invoke(main, [typed, "x"])
    assert res.exit_code == 2
    assert res.output.splitlines()[0].startswith(f"Error: no such command '{typed}'; did you mean '{meant}'?")


@pytest.mark.parametrize(("flags", "level"), [(["-q"], logging.ERROR), (["-v"], logging.INFO), (["-vv"], logging.DEBUG)])
def test_log_options_work_after_the_command(tmp_path: Path, flags: list[str], level: int) -> None:
    root = logging.getLogger()
    before = root.level
    try:
        root.setLevel(logging.WARNING)
        res = CliRunner().invoke(main, ["evaluate", "kinematics", str(tmp_path), *flags])
        assert res.exit_code == 1 and "no recordings found" in res.output  # the command ran, with the option
        assert root.level == level
    finally:
        root.setLevel(before)


@pytest.fixture(scope="module")
def truth_build(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 3 s, 320x180 synthetic flight built with its truth."""
    import yaml

    import dtdata
    from dtdata.synth import SynthSpec, render_flight

    root = tmp_path_factory.mktemp("truth-build")
    res = render_flight(SynthSpec(seconds=3.0, fps=10.0, resolution=(320, 180), seed=3), root / "flight")
    gcps = [{"pixel": [float(v) for v in p], "world": [float(v) for v in w]} for p, w in res.gcps]
    flight = {"id": "f1", "video": str(res.video), "truth": str(res.truth), "altitude": 50, "view": "top-down", "gcps": gcps}
    recipe = {"dataset": {"name": "t", "output": str(root / "build")}, "flights": [flight]}
    (root / "recipe.yaml").write_text(yaml.safe_dump(recipe))
    dtdata.build(root / "recipe.yaml")
    return root / "build"


def test_report_accuracy_is_what_evaluate_kinematics_prints(truth_build: Path) -> None:
    """`dtdata report` says "as dtdata evaluate kinematics": the same minimum track length, the same figures."""
    from dtdata.commands.evaluate import MIN_TRACK_SECONDS as CLI_DEFAULT
    from dtdata.evaluate import MIN_TRACK_SECONDS
    from dtdata.render.recording import dataset_recordings
    from dtdata.render.report import _accuracy

    assert CLI_DEFAULT == MIN_TRACK_SECONDS
    res = CliRunner().invoke(main, ["evaluate", "kinematics", str(truth_build / "f1")])
    assert res.exit_code == 0, res.output
    printed = dict(line.split() for line in res.output.splitlines())
    html = _accuracy(dataset_recordings(truth_build))
    for key, fmt in (("positionErrorMedianM", "{:.3f}"), ("speedErrorMedianKmh", "{:.2f}")):
        assert f"<td>{fmt.format(float(printed[key]))}</td>" in html, (key, printed[key], html)


def test_evaluate_kinematics_on_a_build_folder_names_its_recordings(truth_build: Path) -> None:
    res = CliRunner().invoke(main, ["evaluate", "kinematics", str(truth_build)])
    assert res.exit_code == 2
    assert res.output.splitlines()[0] == (
        f"Error: {truth_build}: is a build folder; expected one of its recordings, e.g. {truth_build / 'f1'} (recordings: f1)"
    )
