"""The dtdata recipe that builds a synthetic flight from its video."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from dtdata.synth.gcps import GCP

SPEED_LIMIT_KMH = 130
DATE = "2026-12-14"
START_TIME = "12:00"


def recipe_dict(
    dataset_name: str,
    flight_id: str,
    altitude: float,
    view: str,
    gcps: tuple[GCP, ...],
    video: str = "video.mp4",
    truth: str = "truth.parquet",
) -> dict[str, Any]:
    """The recipe as plain Python data (only str, int, float, list and dict).

    Example:
        >>> r = recipe_dict("synth", "f1", 50.0, "top-down", (((1.0, 2.0), (3.0, 4.0)),))
        >>> r["flights"][0]["gcps"][0]
        {'pixel': [1.0, 2.0], 'world': [3.0, 4.0]}
    """
    return {
        "dataset": {"name": dataset_name, "output": "build"},
        "flights": [
            {
                "id": flight_id,
                "video": video,
                "truth": truth,
                "altitude": float(altitude),
                "view": view,
                "gcps": [
                    {"pixel": [float(p[0]), float(p[1])], "world": [float(w[0]), float(w[1])]}
                    for p, w in gcps
                ],
                "location": {
                    "id": "synthetic",
                    "speed_limit_kmh": SPEED_LIMIT_KMH,
                    "date": DATE,
                    "start_time": START_TIME,
                },
            }
        ],
    }


class _RecipeDumper(yaml.SafeDumper):
    """Block style, except lists of plain numbers or strings, which stay on one line."""


def _represent_list(dumper: yaml.SafeDumper, data: list[Any]) -> yaml.Node:
    flat = all(isinstance(v, (int, float, str)) for v in data)
    return dumper.represent_sequence("tag:yaml.org,2002:seq", data, flow_style=flat)


_RecipeDumper.add_representer(list, _represent_list)


def write_recipe(path: str | Path, recipe: dict[str, Any]) -> None:
    """Write a recipe dict as YAML (key order kept, point lists inline)."""
    text = yaml.dump(
        recipe, Dumper=_RecipeDumper, sort_keys=False, default_flow_style=False, allow_unicode=True
    )
    Path(path).write_text(text, encoding="utf-8")
