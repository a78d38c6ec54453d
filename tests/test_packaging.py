"""A non-editable install carries the schemas, and `import dtdata` stays light."""

from __future__ import annotations

import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from tests.conftest import REPO


@pytest.fixture(scope="module")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    pytest.importorskip("wheel")
    out = tmp_path_factory.mktemp("wheel")
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(out), str(REPO)],
        check=True,
        capture_output=True,
    )
    (whl,) = out.glob("dtdata-*.whl")
    return whl


def test_wheel_ships_every_schema(wheel: Path) -> None:
    names = set(zipfile.ZipFile(wheel).namelist())
    for f in (REPO / "schemas").glob("*.json"):
        assert f"dtdata/schemas/{f.name}" in names


def test_wheel_ships_every_package(wheel: Path) -> None:
    # A package folder missing from pyproject.toml's list would install without its modules.
    names = set(zipfile.ZipFile(wheel).namelist())
    for init in (REPO / "dtdata").rglob("__init__.py"):
        rel = init.relative_to(REPO).as_posix()
        assert rel in names, f"{rel} is not in the wheel: add its package to [tool.setuptools] packages"
        for module in init.parent.glob("*.py"):
            assert module.relative_to(REPO).as_posix() in names


def test_installed_wheel_finds_its_schemas(wheel: Path, tmp_path: Path) -> None:
    target = tmp_path / "site"
    subprocess.run(
        [sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(target), str(wheel)],
        check=True,
        capture_output=True,
    )
    code = (
        "import dtdata.resources as r, dtdata.validation.schema as s;"
        f"p = r.schema_file('recipe'); assert str(p).startswith({str(target)!r}), p;"
        "print(len(s.columns('tracks')))"
    )
    res = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, env={"PYTHONPATH": str(target)}, capture_output=True, text=True
    )
    assert res.returncode == 0, res.stderr
    # The installed copy reads the same tracks schema as the source tree: every column.
    from dtdata.validation import schema

    assert int(res.stdout) == len(schema.columns("tracks"))


def test_import_dtdata_does_not_load_heavy_packages() -> None:
    code = (
        "import sys, dtdata;"
        "heavy = {'torch', 'onnxruntime', 'ray', 'cv2', 'av', 'pandas', 'pyarrow', 'matplotlib'} & set(sys.modules);"
        "print(sorted(heavy))"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert res.stdout.strip() == "[]"


def test_the_pipeline_loads_scipy_and_filterpy_only_when_it_needs_them() -> None:
    """Commands that only read a recipe or a reference frame start in about a second less."""
    code = (
        "import sys, dtdata.pipeline, dtdata.cli;"
        "print(sorted(m for m in sys.modules if m.split('.')[0] in ('filterpy', 'scipy')))"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert res.stdout.strip() == "[]"
