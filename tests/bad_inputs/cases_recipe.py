"""Recipes and command lines that already get a clear one-line error."""

from __future__ import annotations

from pathlib import Path

from tests.bad_inputs import Assets, Case, write_yaml


def _recipe(folder: Path, assets: Assets, **flight: object) -> list[str]:
    assets.copy_video(folder)
    write_yaml(folder / "recipe.yaml", assets.recipe(**flight))
    return ["build", "recipe.yaml"]


def _missing_recipe(folder: Path, assets: Assets) -> list[str]:
    return ["build", "nope.yaml"]


def _not_yaml(folder: Path, assets: Assets) -> list[str]:
    (folder / "recipe.yaml").write_text("dataset: [unclosed\n")
    return ["build", "recipe.yaml"]


def _missing_video(folder: Path, assets: Assets) -> list[str]:
    write_yaml(folder / "recipe.yaml", assets.recipe(video="gone.mp4"))
    return ["build", "recipe.yaml"]


CASES = [
    Case("missing-recipe", _missing_recipe, 2, r"nope\.yaml"),
    Case("recipe-not-yaml", _not_yaml, 2, r"recipe\.yaml"),
    Case("missing-video", _missing_video, 1, r"gone\.mp4"),
    Case("altitude-text", lambda f, a: _recipe(f, a, altitude="high"), 2, r"flights\[0\]\.altitude"),
    Case("view-unknown", lambda f, a: _recipe(f, a, view="sideways"), 2, r"flights\[0\]\.view"),
    Case("three-gcps", lambda f, a: _recipe(f, a, gcps=a.gcps[:3]), 2, r"flights\[0\]\.gcps"),
    Case(
        "hold-seconds-negative",
        lambda f, a: _recipe(f, a, detector={"hold_seconds": -3}),
        2,
        r"flights\[0\]\.detector\.hold_seconds",
    ),
    Case("tracker-unknown", lambda f, a: _recipe(f, a, tracker={"name": "nope"}), 2, r"tracker.*nope"),
]
