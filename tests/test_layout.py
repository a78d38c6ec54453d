"""The house rules of the layout, which later work must keep (docs/design.md)."""

from __future__ import annotations

import ast

from tests.conftest import REPO

PACKAGE = REPO / "dtdata"
#: Stage packages: they take data and callables, never each other (docs/design.md).
STAGES = ("video", "detect", "track", "geometry", "dataset")


def test_pipeline_only_wires_in_400_lines_and_no_module_is_over_800() -> None:
    assert len((PACKAGE / "pipeline.py").read_text().splitlines()) <= 400
    long = {
        str(p.relative_to(REPO)): n
        for p in PACKAGE.rglob("*.py")
        if (n := len(p.read_text().splitlines())) > 800
    }
    assert not long, f"modules over 800 lines: {long}; split them by idea"


def test_stage_packages_do_not_import_each_other() -> None:
    found = []
    for stage in STAGES:
        for path in (PACKAGE / stage).rglob("*.py"):
            for node in ast.walk(ast.parse(path.read_text())):
                if isinstance(node, ast.ImportFrom) and node.module:
                    parts = node.module.split(".")
                    if parts[0] == "dtdata" and len(parts) > 1 and parts[1] in STAGES and parts[1] != stage:
                        found.append(f"{path.relative_to(REPO)}: from {node.module}")
    assert not found, "stage packages import each other:\n" + "\n".join(found)
