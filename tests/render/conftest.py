"""A small built dataset (two short synthetic flights) shared by the picture tests."""

from __future__ import annotations

from pathlib import Path

import pytest
from click.testing import CliRunner

from dtdata.cli import main
from tests.conftest import write_recipe

SMALL = {"altitude": 50, "view": "top-down", "resolution": "640x360", "seconds": 2.5, "density": "moderate"}


@pytest.fixture(scope="session")
def small_build(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """BUILD with recordings ``a`` (drifting camera) and ``b``, 2.5 s at 640x360 each."""
    root = tmp_path_factory.mktemp("pictures")
    recipe = write_recipe(
        root,
        {
            "dataset": {"name": "pictures", "output": "build"},
            "flights": [
                {"id": "a", "synthetic": {**SMALL, "seed": 5, "jitter": 3.0}},
                {"id": "b", "synthetic": {**SMALL, "seed": 6}},
            ],
        },
    )
    res = CliRunner().invoke(main, ["-q", "build", str(recipe)])
    assert res.exit_code == 0, res.output
    return root / "build"
