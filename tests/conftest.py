"""Shared fixtures: small recipes and synthetic flights made in code."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

REPO = Path(__file__).resolve().parent.parent
SHARED_DATA = REPO.parent / "shared" / "data"


def write_recipe(folder: Path, data: dict, name: str = "recipe.yaml") -> Path:
    """Write a recipe dict as YAML and return its path."""
    path = folder / name
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def square_gcps() -> list[dict]:
    """Six well-spread GCPs of a 10 px = 1 m top-down view."""
    pts = [(100, 100), (1100, 100), (1100, 600), (100, 600), (600, 350), (300, 500)]
    return [{"pixel": [u, v], "world": [u / 10.0, -v / 10.0]} for u, v in pts]


@pytest.fixture
def video_recipe_dict(tmp_path: Path) -> dict:
    """A valid recipe for a video flight (the video file itself is not made)."""
    return {
        "dataset": {"name": "t", "output": "out"},
        "flights": [
            {
                "id": "f1",
                "video": "clip.mp4",
                "altitude": 50,
                "view": "top-down",
                "gcps": square_gcps(),
            }
        ],
    }


@pytest.fixture(autouse=True)
def _root_log_level():
    """Restore the root logger's level after each test (the CLI's -q/-v set it, as in a real process)."""
    import logging

    root = logging.getLogger()
    level = root.level
    yield
    root.setLevel(level)
