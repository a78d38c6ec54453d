"""Safe output folders: staged writes, atomic swaps, and ownership checks.

A build folder carries a marker file, ``.dtdata-build.json``. dtdata refuses
to write into a non-empty folder without it, so it never mixes its files
with someone else's. Each recording is written into a staging folder inside
the build folder and swapped into place only when complete: a failed build
leaves the earlier recording untouched.

Example:
    >>> out = BuildFolder("build/demo", dataset="demo")  # doctest: +SKIP
    >>> with out.stage("demo01") as tmp:  # doctest: +SKIP
    ...     (tmp / "tracks.parquet").write_bytes(b"...")
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import shutil
import uuid
from collections.abc import Iterator
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from dtdata import __version__
from dtdata.errors import OutputError, UsageError

log = logging.getLogger(__name__)

__all__ = ["BuildFolder", "write_json_atomic", "swap_into_place", "MARKER"]

MARKER = ".dtdata-build.json"
RECORDING_MARKER = "manifest.json"
#: Folder of the build that exposes all recordings as partitioned Parquet datasets.
DATASET_VIEW = "_dataset"


def _read_json(path: Path) -> dict[str, Any] | None:
    """A JSON object from ``path``; None where it is unreadable or not an object."""
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def write_json_atomic(path: Path, data: Any) -> None:
    """Write JSON to ``path`` through a temporary file in the same folder."""
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex}.tmp")
    try:
        tmp.write_text(json.dumps(data, indent=2, sort_keys=False, default=str) + "\n", encoding="utf-8")
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def swap_into_place(staging: Path, target: Path, trash: Path, what: str) -> None:
    """Replace ``target`` with the finished folder ``staging``; the old one is removed after.

    If the move fails, the old ``target`` is put back and an
    :class:`OutputError` names ``what`` could not be moved.
    """
    try:
        if target.exists():
            os.replace(target, trash)
        os.replace(staging, target)
    except OSError as exc:
        if trash.exists() and not target.exists():
            os.replace(trash, target)
        raise OutputError(f"{target}: cannot move the finished {what} into place: {exc}") from None
    if trash.exists():
        shutil.rmtree(trash, ignore_errors=True)


class BuildFolder:
    """The output folder of a build.

    Args:
        path: The folder; created if missing.
        dataset: Dataset name, recorded in the marker file.

    Raises:
        UsageError: The folder exists, is not empty, and was not written by
            dtdata; or it is a file.
    """

    def __init__(self, path: str | Path, dataset: str) -> None:
        self.path = Path(path)
        self.dataset = dataset
        self._check_ownership()

    def _check_ownership(self) -> None:
        p = self.path
        if p.exists() and not p.is_dir():
            raise UsageError(f"{p}: output path is a file; expected a folder for the build")
        if not p.exists() or (p / MARKER).is_file():
            return
        entries = [e.name for e in p.iterdir()]
        if entries:
            shown = ", ".join(sorted(entries)[:3]) + (", ..." if len(entries) > 3 else "")
            raise UsageError(
                f"{p}: output folder holds files that dtdata did not write ({shown}); "
                "expected an empty folder or an earlier dtdata build (choose another --out)"
            )

    def ensure(self) -> None:
        """Create the folder and its marker file; a marker of another dtdata version is brought up to date.

        The marker keeps the version that created the folder and names the
        version that last built into it (``dtdataVersion``).
        """
        try:
            self.path.mkdir(parents=True, exist_ok=True)
            marker = self.path / MARKER
            info = _read_json(marker) if marker.is_file() else None
            if info is None:
                info = {"dataset": self.dataset, "created": datetime.now(UTC).isoformat(timespec="seconds")}
            elif info.get("dtdataVersion") == __version__:
                return
            else:
                log.info("%s: built by dtdata %s before; now %s", self.path, info.get("dtdataVersion"), __version__)
                info.setdefault("createdBy", info.get("dtdataVersion"))
            info["dtdataVersion"] = __version__
            write_json_atomic(marker, info)
        except OSError as exc:
            raise OutputError(f"{self.path}: cannot create the output folder: {exc.strerror}") from None

    def check_recording_slot(self, recording_id: str) -> None:
        """Refuse to replace a recording folder that dtdata did not write."""
        target = self.path / recording_id
        if target.exists() and not (target / RECORDING_MARKER).is_file():
            raise UsageError(
                f"{target}: folder exists but is not a dtdata recording (no {RECORDING_MARKER}); "
                "expected to replace only recordings that dtdata wrote"
            )

    @property
    def cache(self) -> Path:
        """Folder for intermediate files (synthetic renders, caches)."""
        return self.path / ".cache"

    @contextlib.contextmanager
    def stage(self, recording_id: str) -> Iterator[Path]:
        """Stage a recording folder; swap it into place when the block succeeds."""
        self.ensure()
        self.check_recording_slot(recording_id)
        tag = uuid.uuid4().hex[:8]
        staging = self.path / f".staging-{recording_id}-{tag}"
        staging.mkdir()
        try:
            yield staging
            self._swap(staging, self.path / recording_id, tag)
        finally:
            if staging.exists():
                shutil.rmtree(staging, ignore_errors=True)

    def _swap(self, staging: Path, target: Path, tag: str) -> None:
        swap_into_place(staging, target, self.path / f".old-{target.name}-{tag}", "recording")

    def write_dataset_view(self, tables: tuple[str, ...]) -> Path:
        """Expose every recording as one partitioned Parquet dataset per table.

        Writes ``<build>/_dataset/<table>/recording=<id>/part-0.parquet`` for
        each recording folder of the build, as hard links to the recording's
        own files (a copy where the file system has no hard links), so the
        data is stored once. pandas (``pd.read_parquet(".../_dataset/tracks")``),
        pyarrow, DuckDB (``read_parquet('.../_dataset/tracks/*/*.parquet',
        hive_partitioning = true)``) and Spark then read all recordings as one
        table with a ``recording`` column. The view is rebuilt in a temporary
        folder and swapped in, so it always matches the finished recordings.
        """
        view = self.path / DATASET_VIEW
        tmp = self.path / f".{DATASET_VIEW}-{uuid.uuid4().hex[:8]}"
        recordings = []
        for d in sorted(self.path.iterdir()):
            if not d.is_dir() or d.name.startswith((".", "_")) or not (d / RECORDING_MARKER).is_file():
                continue
            version = (_read_json(d / RECORDING_MARKER) or {}).get("dtdataVersion")
            if version != __version__:
                # Its tables may follow other schemas or rules: never mix them into one dataset.
                log.warning(
                    "%s: written by dtdata %s, not %s; left out of %s/ (rebuild it with a recipe "
                    "that names it, or remove it)", d, version or "unknown", __version__, DATASET_VIEW,
                )
                continue
            recordings.append(d)
        try:
            for table in tables:
                for rec in recordings:
                    src = rec / f"{table}.parquet"
                    if not src.is_file():
                        continue
                    dst = tmp / table / f"recording={rec.name}" / "part-0.parquet"
                    dst.parent.mkdir(parents=True, exist_ok=True)
                    try:
                        os.link(src, dst)
                    except OSError:
                        shutil.copy2(src, dst)
            tmp.mkdir(exist_ok=True)
        except OSError as exc:
            shutil.rmtree(tmp, ignore_errors=True)
            raise OutputError(f"{view}: cannot write the dataset view: {exc}") from None
        try:
            swap_into_place(tmp, view, self.path / f".old{DATASET_VIEW}-{uuid.uuid4().hex[:8]}", "dataset view")
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
        return view
