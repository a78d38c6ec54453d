"""Cache of intermediate stage results under a build folder.

One file per recording and stage, ``.cache/stages/<recording>/<stage>.pkl``,
holding the key it was made with and the result. A result is reused only
when the key matches, i.e. when everything the stage depends on (dtdata's
version, the video's content hash, the settings) is unchanged; any other
file (another key, another dtdata version, unreadable) is ignored and
replaced. Files are written to a temporary name and renamed, so an
interrupted build never leaves a half-written entry. The cache holds
Python pickles written by dtdata itself; do not put files from elsewhere
into it.

Example:
    >>> store(Path("/tmp/b/.cache"), "f1", "tracking", "k1", [1, 2])  # doctest: +SKIP
    >>> load(Path("/tmp/b/.cache"), "f1", "tracking", "k1")  # doctest: +SKIP
    [1, 2]
"""

from __future__ import annotations

import os
import pickle
import uuid
from pathlib import Path
from typing import Any

__all__ = ["load", "store", "path_of"]

_FORMAT = 1


def path_of(cache: Path, recording: str, stage: str) -> Path:
    """Where a stage's result of a recording is kept."""
    return cache / "stages" / recording / f"{stage}.pkl"


def load(cache: Path, recording: str, stage: str, key: str) -> Any | None:
    """The cached result, or None when absent, stale or unreadable."""
    path = path_of(cache, recording, stage)
    try:
        with path.open("rb") as f:
            entry = pickle.load(f)
    except (OSError, pickle.UnpicklingError, EOFError, AttributeError, ImportError, TypeError, ValueError):
        return None
    if not isinstance(entry, dict) or entry.get("format") != _FORMAT or entry.get("key") != key:
        return None
    return entry.get("value")


def store(cache: Path, recording: str, stage: str, key: str, value: Any) -> None:
    """Keep a stage's result; a failure to write only costs a re-run later."""
    path = path_of(cache, recording, stage)
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex[:8]}.tmp")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with tmp.open("wb") as f:
            pickle.dump({"format": _FORMAT, "key": key, "value": value}, f, protocol=pickle.HIGHEST_PROTOCOL)
        os.replace(tmp, path)
    except OSError:
        tmp.unlink(missing_ok=True)
