"""Every bad input and interruption of tests/bad_inputs/cases_*.py: exit code, first line, no traceback, nothing lost."""

from __future__ import annotations

import importlib
import re
import shutil
from pathlib import Path

import pytest
from click.testing import CliRunner

import dtdata
from dtdata.cli import main
from dtdata.synth import SynthSpec, render_flight
from tests.bad_inputs import Assets, Case, snapshot, unexpected_changes, write_yaml

_HERE = Path(__file__).parent / "bad_inputs"
CASES: list[Case] = [
    c for m in sorted(_HERE.glob("cases_*.py")) for c in importlib.import_module(f"tests.bad_inputs.{m.stem}").CASES
]


@pytest.fixture(scope="session")
def assets(tmp_path_factory: pytest.TempPathFactory) -> Assets:
    root = tmp_path_factory.mktemp("bad-input-assets")
    res = render_flight(SynthSpec(seconds=2.0, fps=10.0, resolution=(320, 180), seed=3), root / "flight")
    gcps = [{"pixel": [float(v) for v in p], "world": [float(v) for v in w]} for p, w in res.gcps]
    a = Assets(res.video, res.truth, gcps, root / "build")
    recipe = a.recipe(video=str(res.video), truth=str(res.truth))
    recipe["dataset"] = {"name": "assets", "output": str(a.build)}
    dtdata.build(write_yaml(root / "recipe.yaml", recipe))
    return a


def test_case_ids_are_unique() -> None:
    ids = [c.id for c in CASES]
    assert len(ids) == len(set(ids)), sorted(i for i in ids if ids.count(i) > 1)


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_bad_input(case: Case, assets: Assets, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    folder = tmp_path / "case"
    folder.mkdir()
    argv = case.setup(folder, assets)
    before = snapshot(folder)
    monkeypatch.chdir(folder)
    result = CliRunner().invoke(main, argv, input=case.stdin, catch_exceptions=True)
    output = result.output
    shown = f"dtdata {' '.join(argv)} -> exit {result.exit_code}:\n{output}"
    # An exception that escaped the CLI is a traceback for the user.
    assert result.exception is None or isinstance(result.exception, SystemExit), (shown, result.exception)
    assert "Traceback" not in output, shown
    assert result.exit_code == case.exit_code, shown
    first = next((line for line in output.splitlines() if line.strip()), "")
    assert re.search(case.first_line, first), f"first line {first!r} does not match {case.first_line!r}\n{shown}"
    extra = unexpected_changes(before, snapshot(folder), case.changes)
    assert not extra, f"changed, added or removed: {extra}\n{shown}"
    shutil.rmtree(folder, ignore_errors=True)
