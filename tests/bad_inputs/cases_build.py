"""Builds: the folder lock, every named input checked first, no skeleton folder, a stage cache that runs no code."""

from __future__ import annotations

import json
import os
import pickle
import shutil
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np

from tests.bad_inputs import Assets, Case, write_yaml


def _same_recipe(folder: Path, assets: Assets, **flight: object) -> dict:
    """The recipe of the assets build (dataset ``assets``), for the video and truth copied into ``folder``."""
    assets.copy_video(folder)
    shutil.copy2(assets.truth, folder / "truth.parquet")
    recipe = assets.recipe(truth="truth.parquet", **flight)
    recipe["dataset"] = {"name": "assets", "output": "build"}
    return recipe


def _dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def _write_lock(folder: Path, pid: int) -> None:
    lock = {"pid": pid, "host": socket.gethostname(), "since": "2026-12-21T10:00:00Z"}
    (folder / "build" / ".dtdata-lock").write_text(json.dumps(lock))


def _locked(folder: Path, assets: Assets) -> list[str]:
    write_yaml(folder / "recipe.yaml", _same_recipe(folder, assets))
    assets.copy_build(folder)
    _write_lock(folder, os.getppid())  # a live process: the one that runs the tests' parent
    return ["-q", "build", "recipe.yaml", "--force"]


def _locked_elsewhere(folder: Path, assets: Assets) -> list[str]:
    write_yaml(folder / "recipe.yaml", _same_recipe(folder, assets))
    assets.copy_build(folder)
    lock = {"pid": 4242, "host": "another-host", "since": "2026-12-21T10:00:00Z"}
    (folder / "build" / ".dtdata-lock").write_text(json.dumps(lock))
    return ["-q", "build", "recipe.yaml"]


def _stale_lock(folder: Path, assets: Assets) -> list[str]:
    write_yaml(folder / "recipe.yaml", _same_recipe(folder, assets))
    assets.copy_build(folder)
    _write_lock(folder, _dead_pid())
    return ["-q", "build", "recipe.yaml"]


def _missing_file(folder: Path, assets: Assets, **flight: object) -> list[str]:
    assets.copy_video(folder)
    write_yaml(folder / "recipe.yaml", assets.recipe(**flight))
    return ["build", "recipe.yaml"]


def _fails_in_flight(folder: Path, assets: Assets) -> list[str]:
    # Passes the recipe check, fails while the flight is built: no folder may be left.
    assets.copy_video(folder)
    write_yaml(folder / "recipe.yaml", assets.recipe(reference_frame=500))
    return ["build", "recipe.yaml", "--out", "new/deeper/build"]


def _fails_in_existing_build(folder: Path, assets: Assets) -> list[str]:
    write_yaml(folder / "recipe.yaml", _same_recipe(folder, assets, reference_frame=500))
    assets.copy_build(folder)
    return ["build", "recipe.yaml"]


def _changed_detections(folder: Path, assets: Assets) -> list[str]:
    import dtdata

    gt = assets.video.parent / "gt.txt"
    shutil.copy2(gt, folder / "dets.txt")
    recipe = assets.recipe(detector={"name": "file", "path": "dets.txt", "format": "mot"})
    assets.copy_video(folder)
    dtdata.build(write_yaml(folder / "recipe.yaml", recipe))
    # Changed after the build: a build must read it again (and here find it broken), not skip the flight.
    (folder / "dets.txt").write_text("1,1,not,a,box\n")
    return ["-q", "build", "recipe.yaml"]


class _Payload:
    """Unpickling this runs code: it writes the file ``ran-code`` into the working folder."""

    def __reduce__(self) -> tuple:
        return (Path.write_text, (Path("ran-code"), "a build folder ran code"))


def _stage_cache_with_code(folder: Path, assets: Assets) -> list[str]:
    from dtdata.building.executor import files_digest

    write_yaml(folder / "recipe.yaml", _same_recipe(folder, assets))
    build = assets.copy_build(folder)
    stages = build / ".cache" / "stages" / "f1"
    stages.mkdir(parents=True, exist_ok=True)
    # The stage results stay bound to the video (so they are looked at), but hold code.
    (stages / "inputs.json").write_text(json.dumps(files_digest({"video": folder / "video.mp4"}), sort_keys=True))
    (stages / "tracking.pkl").write_bytes(pickle.dumps({"format": 1, "key": "k", "value": _Payload()}))
    np.savez(stages / "tracking.npz", __key__=np.array([_Payload()], dtype=object), __format__=np.array(2))
    return ["build", "recipe.yaml", "--force"]


CASES = [
    Case("build-folder-locked-by-a-live-build", _locked, 1, r"build/\.dtdata-lock: another build \(pid \d+"),
    Case("build-folder-locked-on-another-host", _locked_elsewhere, 1, r"\(pid 4242 on host another-host"),
    Case(
        "build-onnx-model-missing",
        lambda f, a: _missing_file(f, a, detector={"name": "onnx", "model": "m.onnx"}),
        1,
        r"m\.onnx: ONNX model of flights\[0\]\.detector\.model not found",
    ),
    Case(
        "build-stale-lock-taken-over",
        _stale_lock,
        0,
        r"^$|\.dtdata-lock",
        changes=("build/.dtdata-lock", "build/.cache/*", "build/_dataset*"),
    ),
    Case(
        "build-detections-file-missing",
        lambda f, a: _missing_file(f, a, detector={"name": "file", "path": "dets.txt", "format": "mot"}),
        1,
        r"dets\.txt: detections file of flights\[0\]\.detector\.path not found",
    ),
    Case(
        "build-tracks-file-missing",
        lambda f, a: _missing_file(f, a, tracks={"path": "tracks.txt", "format": "mot"}),
        1,
        r"tracks\.txt: tracks file of flights\[0\]\.tracks\.path not found",
    ),
    Case(
        "build-truth-file-missing",
        lambda f, a: _missing_file(f, a, truth="truth.parquet"),
        1,
        r"truth\.parquet: ground truth file of flights\[0\]\.truth not found",
    ),
    Case("build-flight-fails-leaves-no-folder", _fails_in_flight, 1, r"flights\[0\]\.reference_frame"),
    Case(
        "build-flight-fails-keeps-the-earlier-build",
        _fails_in_existing_build,
        1,
        r"flights\[0\]\.reference_frame",
        changes=("build/.cache/*", "build/_dataset*"),
    ),
    Case(
        "build-changed-detections-file-is-read-again",
        _changed_detections,
        1,
        r"dets\.txt",
        changes=("build/.cache/*", "build/_dataset*"),
    ),
    Case(
        "build-stage-cache-runs-no-code",
        _stage_cache_with_code,
        0,
        r"f1",
        changes=("build/*",),
    ),
]
