"""Recipes: valid files load into typed objects; bad ones name file and field."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from dtdata.errors import RecipeError
from dtdata.recipe import load_recipe
from tests.conftest import REPO, square_gcps, write_recipe


def test_demo_recipe_loads() -> None:
    r = load_recipe(REPO / "recipes" / "demo.yaml")
    assert r.name == "demo"
    f = r.flights[0]
    assert f.id == "demo01" and f.synthetic is not None
    assert f.altitude == 50 and f.view == "top-down"
    assert f.synthetic.resolution == (1280, 720)
    assert r.output.resolve() == (REPO / "build" / "demo").resolve()


def test_paths_are_relative_to_the_recipe(tmp_path: Path, video_recipe_dict: dict) -> None:
    sub = tmp_path / "sub"
    sub.mkdir()
    r = load_recipe(write_recipe(sub, video_recipe_dict))
    assert r.flights[0].video == sub / "clip.mp4"
    assert r.output == sub / "out"


def test_defaults_and_flight_overrides_merge(tmp_path: Path, video_recipe_dict: dict) -> None:
    video_recipe_dict["defaults"] = {"tracker": {"max_age": 20}, "smoothing": {"method": "moving-average"}}
    video_recipe_dict["flights"][0]["tracker"] = {"min_hits": 5}
    f = load_recipe(write_recipe(tmp_path, video_recipe_dict)).flights[0]
    assert f.settings.tracker.max_age == 20
    assert f.settings.tracker.min_hits == 5
    assert f.settings.tracker.iou_threshold == 0.1  # untouched default
    assert f.settings.smoothing.method == "moving-average"


def _error(tmp_path: Path, data: dict) -> str:
    path = write_recipe(tmp_path, data)
    with pytest.raises(RecipeError) as info:
        load_recipe(path)
    msg = str(info.value)
    assert msg.startswith(str(path)), msg
    assert info.value.exit_code == 2
    return msg


def test_wrong_type_names_the_field_path(tmp_path: Path, video_recipe_dict: dict) -> None:
    video_recipe_dict["flights"].append(dict(video_recipe_dict["flights"][0], id="f2"))
    video_recipe_dict["flights"][1]["gcps"] = square_gcps()
    video_recipe_dict["flights"][1]["gcps"][2]["world"] = ["a", 3]
    msg = _error(tmp_path, video_recipe_dict)
    assert "flights[1].gcps[2].world[0]" in msg and "expected number" in msg


def test_world_pair_must_have_two_numbers(tmp_path: Path, video_recipe_dict: dict) -> None:
    video_recipe_dict["flights"][0]["gcps"][1]["world"] = [1.0]
    msg = _error(tmp_path, video_recipe_dict)
    assert "flights[0].gcps[1].world" in msg and "2 numbers" in msg


def test_unknown_key_is_named_with_allowed_keys(tmp_path: Path, video_recipe_dict: dict) -> None:
    video_recipe_dict["flights"][0]["vidoe"] = "x.mp4"
    msg = _error(tmp_path, video_recipe_dict)
    assert "flights[0].vidoe: unknown key" in msg and "video" in msg


def test_missing_required_field(tmp_path: Path, video_recipe_dict: dict) -> None:
    del video_recipe_dict["flights"][0]["altitude"]
    msg = _error(tmp_path, video_recipe_dict)
    assert "flights[0].altitude" in msg


def test_duplicate_flight_id(tmp_path: Path, video_recipe_dict: dict) -> None:
    video_recipe_dict["flights"].append(dict(video_recipe_dict["flights"][0]))
    msg = _error(tmp_path, video_recipe_dict)
    assert "flights[1].id" in msg and "already used" in msg


def test_fewer_than_four_gcps(tmp_path: Path, video_recipe_dict: dict) -> None:
    video_recipe_dict["flights"][0]["gcps"] = square_gcps()[:3]
    msg = _error(tmp_path, video_recipe_dict)
    assert "flights[0].gcps" in msg and "at least 4" in msg


def test_collinear_gcps(tmp_path: Path, video_recipe_dict: dict) -> None:
    video_recipe_dict["flights"][0]["gcps"] = [
        {"pixel": [10 * i, 5 * i], "world": [i, 0.5 * i]} for i in range(1, 6)
    ]
    msg = _error(tmp_path, video_recipe_dict)
    assert "one line" in msg


def test_repeated_gcp(tmp_path: Path, video_recipe_dict: dict) -> None:
    g = square_gcps()
    g[3] = dict(g[0])
    video_recipe_dict["flights"][0]["gcps"] = g
    msg = _error(tmp_path, video_recipe_dict)
    assert "gcps[3].pixel" in msg and "repeats gcps[0]" in msg


def test_video_and_synthetic_are_exclusive(tmp_path: Path, video_recipe_dict: dict) -> None:
    video_recipe_dict["flights"][0]["synthetic"] = {"seconds": 2}
    msg = _error(tmp_path, video_recipe_dict)
    assert "exactly one of 'video'" in msg


def test_end_before_start(tmp_path: Path, video_recipe_dict: dict) -> None:
    video_recipe_dict["flights"][0].update(start=5, end=2)
    msg = _error(tmp_path, video_recipe_dict)
    assert "flights[0].end" in msg


def test_invalid_yaml_names_the_line(tmp_path: Path) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text("dataset:\n  name: [unclosed\n")
    with pytest.raises(RecipeError, match=r"bad.yaml: invalid YAML at line"):
        load_recipe(path)


def test_missing_recipe_file(tmp_path: Path) -> None:
    with pytest.raises(RecipeError, match="recipe file not found"):
        load_recipe(tmp_path / "nope.yaml")


def test_bad_enum_lists_choices(tmp_path: Path, video_recipe_dict: dict) -> None:
    video_recipe_dict["flights"][0]["view"] = "sideways"
    msg = _error(tmp_path, video_recipe_dict)
    assert "flights[0].view" in msg and "'top-down'" in msg and "'oblique'" in msg


def test_value_of_either_form_says_both(tmp_path: Path, video_recipe_dict: dict) -> None:
    video_recipe_dict["flights"][0]["detector"] = {"scale": 1.5}
    msg = _error(tmp_path, video_recipe_dict)
    assert "flights[0].detector.scale: expected 'auto' or a number > 0 and <= 1, got number 1.5" in msg, msg


def test_a_key_given_twice_names_the_key_and_both_lines(tmp_path: Path, video_recipe_dict: dict) -> None:
    # PyYAML keeps the last of two equal keys silently; a recipe must say so.
    text = yaml.safe_dump(video_recipe_dict, sort_keys=False).replace("  altitude: 50\n", "  altitude: 50\n  altitude: 60\n")
    path = tmp_path / "recipe.yaml"
    path.write_text(text)
    lines = text.splitlines()
    first, second = (i + 1 for i, line in enumerate(lines) if line.strip().startswith("altitude:"))
    with pytest.raises(RecipeError) as info:
        load_recipe(path)
    assert str(info.value) == (
        f"{path}: key 'altitude' given twice in flights[0] (lines {first} and {second}); "
        "expected each key once (YAML would keep only the last)"
    )
    path.write_text("dataset: {name: a, name: b}\nflights: []\n")
    with pytest.raises(RecipeError, match=r"key 'name' given twice in dataset \(lines 1 and 1\)"):
        load_recipe(path)
    # Aliases are fine, an alias inside itself is not (it would recurse forever).
    path.write_text("dataset: &d {name: a}\nflights: &f [*f]\n")
    with pytest.raises(RecipeError, match=r"flights\[0\]: a YAML alias that contains itself"):
        load_recipe(path)


def test_nan_and_infinity_are_refused_where_they_are(tmp_path: Path, video_recipe_dict: dict) -> None:
    video_recipe_dict["flights"][0]["gcps"][3]["world"] = [float("nan"), 2.0]
    msg = _error(tmp_path, video_recipe_dict)
    assert msg.endswith("flights[0].gcps[3].world[0]: expected a finite number, got nan"), msg
    video_recipe_dict["flights"][0]["gcps"][3]["world"] = [1.0, 2.0]
    video_recipe_dict["flights"][0]["gcps"][0]["pixel"] = [float("inf"), 2.0]
    assert "flights[0].gcps[0].pixel[0]: expected a finite number, got inf" in _error(tmp_path, video_recipe_dict)
    video_recipe_dict["flights"][0]["gcps"][0]["pixel"] = [100, 100]
    video_recipe_dict["defaults"] = {"smoothing": {"jerk_std": float("-inf")}}
    assert "defaults.smoothing.jerk_std: expected a finite number, got -inf" in _error(tmp_path, video_recipe_dict)


@pytest.mark.parametrize("date", ["2026-13-45", "2026-02-30", "2026-00-10"])
def test_a_date_that_is_no_day_is_refused(tmp_path: Path, video_recipe_dict: dict, date: str) -> None:
    video_recipe_dict["flights"][0]["location"] = {"date": date}
    msg = _error(tmp_path, video_recipe_dict)
    assert f"flights[0].location.date: '{date}' is not a date of the calendar; expected yyyy-mm-dd" in msg
    # Unquoted, YAML would read it as a timestamp (and crash on it): the same error.
    path = tmp_path / "unquoted.yaml"
    path.write_text(yaml.safe_dump(video_recipe_dict, sort_keys=False).replace(f"'{date}'", date))
    with pytest.raises(RecipeError, match=r"flights\[0\]\.location\.date: .* is not a date of the calendar"):
        load_recipe(path)


def test_an_unquoted_date_is_the_same_as_a_quoted_one(tmp_path: Path, video_recipe_dict: dict) -> None:
    video_recipe_dict["flights"][0]["location"] = {"date": "2026-06-03"}
    path = tmp_path / "r.yaml"
    path.write_text(yaml.safe_dump(video_recipe_dict, sort_keys=False).replace("'2026-06-03'", "2026-06-03"))
    assert "date: 2026-06-03\n" in path.read_text()
    assert load_recipe(path).flights[0].location.date == "2026-06-03"


def test_max_rmse_is_read_and_checked(tmp_path: Path, video_recipe_dict: dict) -> None:
    assert load_recipe(write_recipe(tmp_path, video_recipe_dict)).flights[0].gcp_max_rmse_m is None
    video_recipe_dict["flights"][0]["calibration"] = {"max_rmse_m": 2}
    assert load_recipe(write_recipe(tmp_path, video_recipe_dict)).flights[0].gcp_max_rmse_m == 2.0
    video_recipe_dict["flights"][0]["calibration"] = {"max_rmse_m": 0}
    assert "flights[0].calibration.max_rmse_m: expected a value > 0, got 0" in _error(tmp_path, video_recipe_dict)


def _schema_fields(node: dict, defs: dict, seen: set[str]) -> set[str]:
    names: set[str] = set()
    if "$ref" in node:
        ref = node["$ref"].split("/")[-1]
        if ref in seen:
            return names
        return _schema_fields(defs[ref], defs, seen | {ref})
    for key, sub in node.get("properties", {}).items():
        names.add(key)
        names |= _schema_fields(sub, defs, seen)
    if "items" in node and isinstance(node["items"], dict):
        names |= _schema_fields(node["items"], defs, seen)
    return names


def test_docs_describe_every_recipe_field() -> None:
    from dtdata.resources import load_json_schema

    schema = load_json_schema("recipe")
    names = _schema_fields(schema, schema["$defs"], set())
    doc = (REPO / "docs" / "recipe.md").read_text()
    missing = sorted(n for n in names if f"`{n}`" not in doc and f".{n}`" not in doc)
    assert not missing, f"docs/recipe.md does not describe: {missing}"
