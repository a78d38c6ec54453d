"""Output paths below a file: every command that writes refuses them with exit 2, before any work."""

from __future__ import annotations

from pathlib import Path

from tests.bad_inputs import Assets, Case, write_yaml


def _notes(folder: Path) -> None:
    (folder / "notes.txt").write_text("mine\n")


def _with_build(folder: Path, assets: Assets, *argv: str) -> list[str]:
    assets.copy_build(folder)
    _notes(folder)
    return list(argv)


def _with_recipe(folder: Path, assets: Assets, *argv: str) -> list[str]:
    assets.copy_video(folder)
    write_yaml(folder / "recipe.yaml", assets.recipe())
    _notes(folder)
    return list(argv)


CASES = [
    Case(
        "out-plot-below-file",
        lambda f, a: _with_build(f, a, "plot", "build", "--out", "notes.txt/plots"),
        2,
        r"notes\.txt/plots: notes\.txt is a file",
    ),
    Case(
        "out-report-below-file",
        lambda f, a: _with_build(f, a, "report", "build", "--out", "notes.txt/report"),
        2,
        r"notes\.txt/report: notes\.txt is a file",
    ),
    Case(
        "out-reference-frame-below-file",
        lambda f, a: _with_recipe(f, a, "reference-frame", "recipe.yaml", "--flight", "f1", "--out", "notes.txt/ref.png"),
        2,
        r"notes\.txt/ref\.png: notes\.txt is a file",
    ),
    Case(
        "out-calibrate-json-below-file",
        lambda f, a: _with_recipe(f, a, "calibrate", "recipe.yaml", "--flight", "f1", "--json", "notes.txt/c.json"),
        2,
        r"--json notes\.txt/c\.json: notes\.txt is a file",
    ),
    Case(
        "out-calibrate-png-below-file",
        lambda f, a: _with_recipe(f, a, "calibrate", "recipe.yaml", "--flight", "f1", "--png", "notes.txt/c.png"),
        2,
        r"notes\.txt/c\.png: notes\.txt is a file",
    ),
]
