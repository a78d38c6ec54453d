"""Files that ship with dtdata: the JSON Schemas in ``schemas/``, and its own source.

In a source checkout the schemas live in the top-level ``schemas/`` folder; an
installed wheel carries the same files as package data of ``dtdata.schemas``.
"""

from __future__ import annotations

import hashlib
import json
from functools import cache
from importlib import resources
from pathlib import Path
from typing import Any

from dtdata.errors import SchemaError


def schema_file(name: str) -> Path:
    """Path of ``schemas/<name>.schema.json``, from a wheel or a checkout."""
    filename = f"{name}.schema.json"
    try:
        candidate = Path(str(resources.files("dtdata.schemas") / filename))
        if candidate.is_file():
            return candidate
    except (ModuleNotFoundError, TypeError):
        pass
    candidate = Path(__file__).resolve().parent.parent / "schemas" / filename
    if candidate.is_file():
        return candidate
    raise SchemaError(f"schema file {filename} not found in the dtdata installation")


@cache
def _load(name: str) -> str:
    return schema_file(name).read_text(encoding="utf-8")


def load_json_schema(name: str) -> dict[str, Any]:
    """Parsed ``schemas/<name>.schema.json`` (a fresh copy each call)."""
    try:
        return json.loads(_load(name))
    except json.JSONDecodeError as exc:
        raise SchemaError(f"{schema_file(name)}: invalid JSON: {exc}") from None


@cache
def _source_digest(subpackage: str = "") -> str:
    """SHA-256 (first 12 hex digits) of every Python source file of the installed package (or one subpackage)."""
    root = Path(__file__).resolve().parent / subpackage
    h = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        h.update(path.relative_to(root).as_posix().encode())
        h.update(b"\0")
        h.update(path.read_bytes())
        h.update(b"\0")
    return h.hexdigest()[:12]


def code_version() -> str:
    """dtdata's version and a digest of its source, for the keys of build caches.

    Two checkouts of the same version at different commits (a detector
    changed in between) differ here, so a cache that one left is not read by
    the other.
    """
    import dtdata

    return f"{dtdata.__version__}+src.{_source_digest()}"


def synth_version() -> str:
    """dtdata's version and a digest of the synthetic renderer's source, for the key of rendered flights.

    A rendered flight is reused while neither changes; a change anywhere
    else in dtdata does not render it again.
    """
    import dtdata

    return f"{dtdata.__version__}+synth.{_source_digest('synth')}"
