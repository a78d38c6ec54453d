"""The command line itself: mistyped commands, -q/-v after the command, output files that cannot be
written, `validate` naming what it read, and `evaluate kinematics` given the wrong thing."""

from __future__ import annotations

from pathlib import Path

from tests.bad_inputs import Assets, Case


def _build(folder: Path, assets: Assets, *argv: str) -> list[str]:
    assets.copy_build(folder)
    return list(argv)


def _highd_drop(folder: Path, assets: Assets, where: str = "drop") -> Path:
    """The assets' build exported as highD into ``folder/where`` (its recording is ``01_``)."""
    from dtdata.formats._common import export_build

    export_build(assets.build, "highd", folder / where)
    return folder / where


def _highd_file_and_broken_drop_below(folder: Path, assets: Assets) -> list[str]:
    # The bug: naming one recording's file validated another drop in a folder below it.
    drop = _highd_drop(folder, assets)
    below = _highd_drop(folder, assets, "drop/old")
    (below / "01_tracks.csv").write_text("frame,id\nnot,numbers\n")
    return ["validate", str(drop.relative_to(folder) / "01_tracks.csv"), "--format", "highd"]


def _highd_other_file(folder: Path, assets: Assets) -> list[str]:
    below = _highd_drop(folder, assets, "drop/old")
    (below.parent / "notes.txt").write_text("my notes")
    return ["validate", "drop/notes.txt", "--format", "highd"]


def _highd_folder_above(folder: Path, assets: Assets) -> list[str]:
    _highd_drop(folder, assets, "release/data")
    return ["validate", "release", "--format", "highd"]


def _not_parquet_truth(folder: Path, assets: Assets) -> list[str]:
    assets.copy_build(folder)
    (folder / "truth.parquet").write_text("frame,trackId\n0,1\n")
    return ["evaluate", "kinematics", "build/f1", "--truth", "truth.parquet"]


def _empty_truth(folder: Path, assets: Assets) -> list[str]:
    assets.copy_build(folder)
    (folder / "truth.parquet").write_bytes(b"")
    return ["evaluate", "kinematics", "build/f1", "--truth", "truth.parquet"]


def _json_parent_is_file(folder: Path, assets: Assets) -> list[str]:
    assets.copy_build(folder)
    (folder / "notes.txt").write_text("mine")
    return ["validate", "build", "--json", "notes.txt/report.json"]


def _json_over_a_folder(folder: Path, assets: Assets) -> list[str]:
    assets.copy_build(folder)
    (folder / "out").mkdir()
    return ["validate", "build", "--json", "out"]


CASES = [
    # A command name that does not exist, or almost does.
    Case("cli-unknown-command", lambda f, a: ["nope"], 2, r"no such command 'nope'.*commands: build"),
    Case("cli-typo-suggests-build", lambda f, a: ["biuld", "recipe.yaml"], 2, r"'biuld'; did you mean 'build'\?"),
    Case(
        "cli-typo-in-subcommand",
        lambda f, a: ["evaluate", "kinematic", "x"],
        2,
        r"'kinematic'; did you mean 'kinematics'\?.*dtdata evaluate",
    ),
    Case("cli-unknown-option-first-line", lambda f, a: ["validate", ".", "--strcit"], 2, r"--strcit"),
    # -q and -v after the command.
    Case("cli-quiet-after-command", lambda f, a: _build(f, a, "validate", "build", "-q"), 0, r"^$"),
    Case("cli-verbose-after-command", lambda f, a: _build(f, a, "validate", "build", "-v"), 0, r"^checked build/f1: tracks\.parquet"),
    Case("cli-quiet-after-subcommand-of-group", lambda f, a: _build(f, a, "evaluate", "kinematics", "build/f1", "-q"), 0, r"trueVehicles"),
    # Item 8: the remaining tracebacks.
    Case(
        "cli-validate-json-folder-missing",
        lambda f, a: _build(f, a, "validate", "build", "--json", "nodir/report.json"),
        2,
        r"--json nodir/report\.json: the folder nodir does not exist",
    ),
    Case("cli-validate-json-parent-is-file", _json_parent_is_file, 2, r"--json notes\.txt/report\.json: notes\.txt is a file"),
    Case("cli-validate-json-is-a-folder", _json_over_a_folder, 2, r"'--json'.*out"),
    Case("cli-evaluate-truth-not-parquet", _not_parquet_truth, 1, r"truth\.parquet: cannot read the ground truth: not a Parquet file"),
    Case("cli-evaluate-truth-empty", _empty_truth, 1, r"truth\.parquet: .*empty file \(0 bytes\)"),
    Case(
        "cli-evaluate-truth-not-a-truth-table",
        lambda f, a: _build(f, a, "evaluate", "kinematics", "build/f1", "--truth", "build/f1/tracksMeta.parquet"),
        1,
        r"tracksMeta\.parquet: not a ground-truth table: no column",
    ),
    Case(
        "cli-evaluate-json-folder-missing",
        lambda f, a: _build(f, a, "evaluate", "kinematics", "build/f1", "--json", "nodir/m.json"),
        2,
        r"--json nodir/m\.json",
    ),
    Case(
        "cli-evaluate-tracks-json-folder-missing",
        lambda f, a: _build(f, a, "evaluate", "tracks", "--gt", "build/f1", "--pred", "build/f1", "--json", "nodir/t.json"),
        2,
        r"--json nodir/t\.json",
    ),
    # Item 12: a build folder where a recording is expected.
    Case(
        "cli-evaluate-build-folder",
        lambda f, a: _build(f, a, "evaluate", "kinematics", "build"),
        2,
        r"build: is a build folder; expected one of its recordings, e\.g\. build/f1 \(recordings: f1\)",
    ),
    # Item 9: validate exactly what was named, and say which files.
    Case("cli-validate-names-its-files", lambda f, a: _build(f, a, "validate", "build"), 0, r"^checked build/f1: tracks\.parquet, tracksMeta\.parquet"),
    Case(
        "cli-validate-highd-file-is-its-recording-only",
        _highd_file_and_broken_drop_below,
        0,
        r"^checked drop: 01_tracks\.csv, 01_tracksMeta\.csv, 01_recordingMeta\.csv$",
    ),
    Case("cli-validate-highd-other-file-names-it", _highd_other_file, 1, r"^checked drop/notes\.txt: no files"),
    Case("cli-validate-highd-folder-above-names-drop", _highd_folder_above, 0, r"^checked release/data: 01_tracks\.csv"),
    Case(
        "cli-validate-table-file",
        lambda f, a: _build(f, a, "validate", "build/f1/tracksMeta.parquet"),
        0,
        r"^checked build/f1: tracksMeta\.parquet$",
    ),
]
