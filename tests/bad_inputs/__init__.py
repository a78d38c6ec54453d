"""Bad input and interruptions, as a table: each case is a setup, a command line and what the user must see.

A case module ``tests/bad_inputs/cases_<area>.py`` holds ``CASES``, a list of
:class:`Case`; ``tests/test_bad_inputs.py`` runs every case of every module.
Each run asserts, as a user would see it:

- the exit code (0 success, 1 data error, 2 recipe or usage error);
- the first line of the output matches ``first_line`` (a regular expression
  that names the file or the field, and what was expected);
- no ``Traceback`` anywhere in the output;
- the folder is as it was, file for file (content included), but for the
  paths matched by ``changes`` (glob patterns, relative to the case's
  folder): the documented result of the command.

A case's ``setup(folder, assets)`` writes its files into ``folder`` (the
working directory of the command) and returns the command's arguments.
``assets`` gives small shared inputs made once per test session
(:class:`Assets`): a 2 s synthetic video with its GCPs, and a finished build
of it, to copy from.
"""

from __future__ import annotations

import fnmatch
import hashlib
import os
import shutil
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import yaml

__all__ = ["Case", "Assets", "snapshot", "write_yaml"]


@dataclass(frozen=True)
class Assets:
    """Inputs shared by every case (never modified: copy them into the case's folder)."""

    video: Path  # 320x180, 2 s, 10 fps synthetic flight
    truth: Path
    gcps: list[dict]  # [{"pixel": [u, v], "world": [x, y]}, ...] of the video
    build: Path  # a finished build of the video (dataset "assets", recording "f1")

    def recipe(self, video: str = "video.mp4", **flight: object) -> dict:
        """A valid recipe dict for the video copied as ``video`` into the case's folder."""
        f = {"id": "f1", "video": video, "altitude": 50, "view": "top-down", "gcps": self.gcps}
        f.update(flight)
        return {"dataset": {"name": "bad", "output": "build"}, "flights": [f]}

    def copy_video(self, folder: Path, name: str = "video.mp4") -> Path:
        """The video copied into ``folder``."""
        return Path(shutil.copy2(self.video, folder / name))

    def copy_build(self, folder: Path, name: str = "build") -> Path:
        """The finished build copied into ``folder``."""
        return Path(shutil.copytree(self.build, folder / name))


@dataclass(frozen=True)
class Case:
    """One bad input or interruption, and what the user must see.

    Attributes:
        id: Short name (the pytest id).
        setup: ``(folder, assets) -> argv`` of ``dtdata``.
        exit_code: Expected exit code.
        first_line: Regular expression the first output line must match (``re.search``).
        changes: Glob patterns of paths the command may add, change or remove.
        stdin: Text fed to the command.
    """

    id: str
    setup: Callable[[Path, Assets], list[str]]
    exit_code: int
    first_line: str
    changes: tuple[str, ...] = ()
    stdin: str | None = None
    extra: dict = field(default_factory=dict)


def write_yaml(path: Path, data: object) -> Path:
    """Write ``data`` as YAML."""
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def snapshot(folder: Path) -> dict[str, str]:
    """Every path under ``folder`` with a digest of its content (folders as ``<dir>``)."""
    out: dict[str, str] = {}
    for root, dirs, files in os.walk(folder):
        for d in dirs:
            out[os.path.relpath(os.path.join(root, d), folder)] = "<dir>"
        for f in files:
            p = os.path.join(root, f)
            out[os.path.relpath(p, folder)] = hashlib.sha256(Path(p).read_bytes()).hexdigest()
    return out


def unexpected_changes(before: dict[str, str], after: dict[str, str], allowed: tuple[str, ...]) -> list[str]:
    """Paths added, removed or changed that no pattern of ``allowed`` matches."""
    changed = {p for p in before.keys() | after.keys() if before.get(p) != after.get(p)}
    return sorted(p for p in changed if not any(fnmatch.fnmatch(p, pat) for pat in allowed))
