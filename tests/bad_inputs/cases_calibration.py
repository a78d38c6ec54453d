"""Recipe values checked before any work, and calibrations that must stop a build (ids ``cal-``).

Every value of a recipe is checked when it is loaded (a key given twice,
NaN or infinity, a date that is not a day of the calendar), a GCP pixel
outside the video's frame as soon as its size is known (a recipe error,
exit 2), and a GCP fit beyond ``calibration.max_rmse_m`` before detection
(a data error, exit 1, with the calibration report). Large (UTM-size)
world coordinates and mirrored frames that fit well still build.
"""

from __future__ import annotations

from pathlib import Path

import yaml

from tests.bad_inputs import Assets, Case, write_yaml

# A build that succeeds writes its folder; nothing else may change.
_BUILT = ("build", "build/*")
# ... and its first line is the progress of the flight's first stage.
_BUILT_LINE = r"^f1: register \[#+\] 20/20 frames"


def _build(folder: Path, assets: Assets, **flight: object) -> list[str]:
    assets.copy_video(folder)
    write_yaml(folder / "recipe.yaml", assets.recipe(**flight))
    return ["build", "recipe.yaml"]




def _second_flight_fails(folder: Path, assets: Assets) -> list[str]:
    """Two flights of one video; the second's GCPs hold a blunder."""
    assets.copy_video(folder)
    recipe = assets.recipe()
    second = dict(recipe["flights"][0], id="f2", gcps=_gcps(assets, world=_blunder))
    recipe["flights"].append(second)
    write_yaml(folder / "recipe.yaml", recipe)
    return ["build", "recipe.yaml"]


def _calibrate(folder: Path, assets: Assets, **flight: object) -> list[str]:
    _build(folder, assets, **flight)
    return ["calibrate", "recipe.yaml", "--flight", "f1"]


def _gcps(assets: Assets, world=None, pixel=None) -> list[dict]:
    """The assets' GCPs with ``world(i, [x, y])`` and ``pixel(i, [u, v])`` applied to each."""
    out = []
    for i, g in enumerate(assets.gcps):
        w, p = list(g["world"]), list(g["pixel"])
        out.append({"pixel": pixel(i, p) if pixel else p, "world": world(i, w) if world else w})
    return out


def _text_recipe(folder: Path, assets: Assets, extra_lines: str, where: str = "flight") -> list[str]:
    """A recipe written as text, with ``extra_lines`` added to the flight (or the top level)."""
    assets.copy_video(folder)
    data = assets.recipe()
    text = yaml.safe_dump(data, sort_keys=False)
    if where == "flight":
        text = text.replace("  altitude: 50\n", "  altitude: 50\n" + extra_lines, 1)
    else:
        text += extra_lines
    (folder / "recipe.yaml").write_text(text)
    return ["build", "recipe.yaml"]


def _blunder(i: int, w: list[float]) -> list[float]:
    return [w[0] + 20.0, w[1] - 15.0] if i == 1 else w


def _mirror(i: int, w: list[float]) -> list[float]:
    return [w[0], -w[1]]


def _mirror_and_blunder(i: int, w: list[float]) -> list[float]:
    return _mirror(i, _blunder(i, w))


def _utm(i: int, w: list[float]) -> list[float]:
    return [w[0] + 512_345.0, w[1] + 5_432_100.0]


CASES = [
    # -- checked when the recipe is loaded ----------------------------------------
    Case(
        "cal-duplicate-key",
        lambda f, a: _text_recipe(f, a, "  altitude: 60\n"),
        2,
        r"recipe\.yaml: key 'altitude' given twice in flights\[0\] \(lines \d+ and \d+\)",
    ),
    Case(
        "cal-duplicate-key-top-level",
        lambda f, a: _text_recipe(f, a, "dataset: {name: other}\n", where="top"),
        2,
        r"recipe\.yaml: key 'dataset' given twice at the top level \(lines 1 and \d+\)",
    ),
    Case(
        "cal-date-impossible",
        lambda f, a: _build(f, a, location={"date": "2026-13-45"}),
        2,
        r"recipe\.yaml: flights\[0\]\.location\.date: '2026-13-45' is not a date of the calendar",
    ),
    Case(
        "cal-date-impossible-unquoted",
        lambda f, a: _text_recipe(f, a, "  location: {date: 2026-02-30}\n"),
        2,
        r"flights\[0\]\.location\.date: '2026-02-30' is not a date",
    ),
    Case(
        "cal-date-wrong-form",
        lambda f, a: _build(f, a, location={"date": "14.05.2026"}),
        2,
        r"flights\[0\]\.location\.date",
    ),
    Case(
        "cal-gcp-world-nan",
        lambda f, a: _build(f, a, gcps=_gcps(a, world=lambda i, w: [float("nan"), w[1]] if i == 2 else w)),
        2,
        r"recipe\.yaml: flights\[0\]\.gcps\[2\]\.world\[0\]: expected a finite number, got nan",
    ),
    Case(
        "cal-gcp-world-inf",
        lambda f, a: _build(f, a, gcps=_gcps(a, world=lambda i, w: [w[0], float("-inf")] if i == 0 else w)),
        2,
        r"flights\[0\]\.gcps\[0\]\.world\[1\]: expected a finite number, got -inf",
    ),
    Case(
        "cal-pitch-overflow",
        lambda f, a: _text_recipe(f, a, "  pitch: 1.0e+999\n"),
        2,
        r"flights\[0\]\.pitch: expected a finite number, got inf",
    ),
    Case(
        "cal-max-rmse-negative",
        lambda f, a: _build(f, a, calibration={"max_rmse_m": -1}),
        2,
        r"flights\[0\]\.calibration\.max_rmse_m: expected a value > 0",
    ),
    # -- checked once the video's size is known, before detection -------------------
    Case(
        "cal-gcp-outside-frame",
        lambda f, a: _build(f, a, gcps=_gcps(a, pixel=lambda i, p: [p[0] + 400.0, p[1]] if i == 3 else p)),
        2,
        r"flights\[0\] \(f1\)\.gcps\[3\]\.pixel: \[[0-9.]+, [0-9.]+\] is outside the 320x180 reference frame",
    ),
    Case(
        "cal-gcp-outside-frame-calibrate",
        lambda f, a: _calibrate(f, a, gcps=_gcps(a, pixel=lambda i, p: [p[0], -5.0] if i == 0 else p)),
        2,
        r"flights\[0\] \(f1\)\.gcps\[0\]\.pixel: .* is outside the 320x180",
    ),
    Case(
        # Found before the first flight is built: no build folder is made.
        "cal-second-flight-fails-before-the-first-is-built",
        _second_flight_fails,
        1,
        r"flights\[1\] \(f2\)\.gcps: calibration failed",
    ),
    Case(
        "cal-fit-beyond-max-rmse",
        lambda f, a: _build(f, a, gcps=_gcps(a, world=_blunder)),
        1,
        r"flights\[0\] \(f1\)\.gcps: calibration failed: the GCPs' residual RMS is [0-9.]+ m, over "
        r"calibration\.max_rmse_m",
    ),
    Case(
        "cal-fit-beyond-max-rmse-calibrate",
        lambda f, a: _calibrate(f, a, gcps=_gcps(a, world=_blunder)),
        1,
        r"flights\[0\] \(f1\)\.gcps: calibration failed",
    ),
    Case(
        "cal-poor-fit-and-mirror",
        lambda f, a: _build(f, a, gcps=_gcps(a, world=_mirror_and_blunder)),
        1,
        r"calibration failed: .*also a mirror image of the pixels .*both were found",
    ),
    Case(
        "cal-max-rmse-set-too-low",
        lambda f, a: _build(f, a, gcps=_gcps(a, world=lambda i, w: [w[0] + (0.05 if i == 1 else 0.0), w[1]]),
                            calibration={"max_rmse_m": 0.001}),
        1,
        r"calibration\.max_rmse_m 0\.00 m \(as the recipe sets it\)",
    ),
    # -- documented results: these build --------------------------------------------
    Case(
        "cal-max-rmse-raised-builds",
        lambda f, a: _build(f, a, gcps=_gcps(a, world=_blunder), calibration={"max_rmse_m": 100}),
        0,
        _BUILT_LINE,
        changes=_BUILT,
    ),
    Case(
        "cal-mirror-that-fits-builds",
        lambda f, a: _build(f, a, gcps=_gcps(a, world=_mirror)),
        0,
        _BUILT_LINE,
        changes=_BUILT,
    ),
    Case(
        "cal-utm-coordinates-build",
        lambda f, a: _build(f, a, gcps=_gcps(a, world=_utm)),
        0,
        _BUILT_LINE,
        changes=_BUILT,
    ),
]
