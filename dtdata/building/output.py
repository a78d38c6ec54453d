"""Safe output folders: staged writes, atomic swaps, and ownership checks.

A build folder carries a marker file, ``.dtdata-build.json``. dtdata refuses
to write into a non-empty folder without it, so it never mixes its files
with someone else's. Each recording is written into a staging folder inside
the build folder and swapped into place only when complete: a failed build
leaves the earlier recording untouched.

A build folder belongs to one dataset (``dataset`` in the marker): a build
of another dataset is refused there, so two datasets never merge. A
rebuilt recording keeps the files a user put in its folder. Staging
folders left by a build that was killed (``kill -9``, a power cut) are
removed by the next one: each writer holds a lock file (``.stage-<tag>.lock``)
while its staging folders exist, and a folder whose lock nobody holds is
stale.

Example:
    >>> out = BuildFolder("build/demo", dataset="demo")  # doctest: +SKIP
    >>> with out.stage("demo01") as tmp:  # doctest: +SKIP
    ...     (tmp / "tracks.parquet").write_bytes(b"...")
"""

from __future__ import annotations

import contextlib
import errno
import json
import logging
import os
import re
import shutil
import uuid
from collections.abc import Iterator
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from dtdata import __version__
from dtdata.building.lock import LOCK_NAME
from dtdata.errors import OutputError, UsageError

log = logging.getLogger(__name__)

__all__ = ["BuildFolder", "write_json_atomic", "write_text_atomic", "swap_into_place", "MARKER", "check_parents", "writer_lock", "clean_stale"]

MARKER = ".dtdata-build.json"
RECORDING_MARKER = "manifest.json"
#: Folder of the build that exposes all recordings as partitioned Parquet datasets.
DATASET_VIEW = "_dataset"
#: Files that dtdata writes into a recording folder (in this version or an earlier one);
#: any other file there is the user's and is kept when the recording is rebuilt.
RECORDING_FILES = frozenset(
    {
        "tracks.parquet", "tracksMeta.parquet", "recordingMeta.parquet", "frames.parquet",
        "manifest.json", "calibration.json", "calibration.png", "reference.png",
    }
)
_TAGGED = re.compile(r"^\.(?:staging-.+|old-.+|_dataset|old_dataset|.+\.staging|.+\.old)-([0-9a-f]{8})$")


def check_parents(path: Path, what: str) -> None:
    """Refuse a path below a file (``notes.txt/out``): a usage error, as a path that is a file is.

    Raises:
        UsageError: A folder above ``path`` is a file.
    """
    for parent in Path(path).parents:
        if parent.exists():
            if not parent.is_dir():
                raise UsageError(f"{path}: {parent} is a file, not a folder; expected a folder for the {what}")
            return


@contextlib.contextmanager
def writer_lock(folder: Path, tag: str) -> Iterator[None]:
    """Hold ``folder/.stage-<tag>.lock`` while the block writes the folders tagged ``tag``.

    The lock (``flock``) dies with the process, so :func:`clean_stale` can
    tell the folders of a killed writer from those of a live one. Where the
    platform has no ``flock``, no lock is taken and nothing is cleaned.

    Raises:
        OutputError: The lock file cannot be made (the folder is not writable).
    """
    try:
        import fcntl
    except ImportError:  # pragma: no cover - Windows
        yield
        return
    path = folder / f".stage-{tag}.lock"
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o644)
    except OSError as exc:
        raise OutputError(f"{folder}: cannot write into the folder: {exc.strerror or exc}") from None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        os.write(fd, f"{os.getpid()}\n".encode())
        yield
    finally:
        with contextlib.suppress(OSError):
            path.unlink()
        os.close(fd)


def _held(folder: Path, tag: str) -> bool:
    """Whether a live writer holds the lock of ``tag`` (a lock just being made counts as held)."""
    import fcntl

    path = folder / f".stage-{tag}.lock"
    try:
        fd = os.open(path, os.O_RDWR)
    except FileNotFoundError:
        return False
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            return True
        # Free: the writer is dead, unless it has only just made the file.
        return os.fstat(fd).st_size == 0 and datetime.now(UTC).timestamp() - os.fstat(fd).st_mtime < 60
    finally:
        os.close(fd)


def clean_stale(folder: Path, prefix: str = ".") -> list[str]:
    """Remove what a killed writer left in ``folder``: staging folders, old copies and their locks.

    Where a writer died between the two renames of a swap, the earlier
    folder (``.old-<name>-<tag>``) is put back in place. Folders of live
    writers (their lock is held) are left alone. Only names that start
    with ``prefix`` are looked at (an export cleans only its own, in a
    folder of the user's).

    Returns:
        The names removed or put back.
    """
    try:
        import fcntl  # noqa: F401
    except ImportError:  # pragma: no cover - Windows
        return []
    done: list[str] = []
    try:
        entries = list(folder.iterdir())
    except OSError:
        return done
    for entry in entries:
        m = _TAGGED.match(entry.name)
        if m is None or not entry.name.startswith(prefix) or not entry.is_dir() or _held(folder, m.group(1)):
            continue
        name = entry.name
        target = None
        if name.startswith(".old-"):
            target = folder / name[len(".old-"): -9]
        elif name.endswith(f".old-{m.group(1)}") and not name.startswith(".old_"):
            target = folder / name[1: -len(".old-") - 8]
        if target is not None and not target.exists():
            with contextlib.suppress(OSError):
                os.replace(entry, target)
                done.append(f"{name} -> {target.name}")
                continue
        shutil.rmtree(entry, ignore_errors=True)
        done.append(name)
    for lock in folder.glob(".stage-*.lock"):
        tag = lock.name[len(".stage-"): -len(".lock")]
        if not _held(folder, tag):
            with contextlib.suppress(OSError):
                lock.unlink()
    if done:
        log.info("%s: removed what an interrupted run left: %s", folder, ", ".join(done))
    return done


def _keep_user_files(old: Path, new: Path) -> list[str]:
    """Hard-link (or copy) into ``new`` what a user put in the recording folder ``old``.

    Everything that dtdata does not write (:data:`RECORDING_FILES`, its
    hidden temporary files) and that ``new`` does not hold is kept.
    """
    kept = []
    for entry in sorted(old.iterdir()):
        name = entry.name
        if name in RECORDING_FILES or (name.startswith(".") and name.endswith(".tmp")) or (new / name).exists():
            continue
        if entry.is_dir() and not entry.is_symlink():
            shutil.copytree(entry, new / name, symlinks=True, copy_function=_link_or_copy)
        else:
            _link_or_copy(entry, new / name)
        kept.append(name)
    return kept


def _link_or_copy(src: str | Path, dst: str | Path) -> None:
    if Path(src).is_symlink():
        os.symlink(os.readlink(src), dst)
        return
    try:
        os.link(src, dst)
    except OSError:
        shutil.copy2(src, dst)


def _read_json(path: Path) -> dict[str, Any] | None:
    """A JSON object from ``path``; None where it is unreadable or not an object."""
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def write_text_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file in the same folder: the file is
    replaced whole or not at all (an OSError leaves the old one, and no temporary file)."""
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex}.tmp")
    try:
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def write_json_atomic(path: Path, data: Any) -> None:
    """Write JSON to ``path`` through a temporary file in the same folder."""
    write_text_atomic(path, json.dumps(data, indent=2, sort_keys=False, default=str) + "\n")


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
        if not p.exists():
            check_parents(p, "build")
            return
        if (p / MARKER).is_file():
            other = (_read_json(p / MARKER) or {}).get("dataset")
            if isinstance(other, str) and other != self.dataset:
                raise UsageError(
                    f"{p}: holds a build of dataset {other!r}, not {self.dataset!r} (dataset.name); "
                    "expected a folder of its own for each dataset (choose another --out or dataset.output)"
                )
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
        version that last built into it (``dtdataVersion``). What an
        interrupted build left (stale staging folders) is removed.
        """
        try:
            self.path.mkdir(parents=True, exist_ok=True)
            clean_stale(self.path)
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
        """Stage a recording folder; swap it into place when the block succeeds.

        Files a user put into the earlier recording folder (anything that is
        not one of :data:`RECORDING_FILES`) are carried over into the new one.
        """
        self.ensure()
        self.check_recording_slot(recording_id)
        tag = uuid.uuid4().hex[:8]
        staging = self.path / f".staging-{recording_id}-{tag}"
        with writer_lock(self.path, tag):
            staging.mkdir()
            try:
                yield staging
                self._swap(staging, self.path / recording_id, tag)
            finally:
                if staging.exists():
                    shutil.rmtree(staging, ignore_errors=True)

    def _swap(self, staging: Path, target: Path, tag: str) -> None:
        if target.is_dir():
            kept = _keep_user_files(target, staging)
            if kept:
                log.warning("%s: kept %s (not written by dtdata) in the rebuilt recording", target, ", ".join(kept))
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
        tag = uuid.uuid4().hex[:8]
        with writer_lock(self.path, tag):
            return self._write_dataset_view(tables, tag)

    def _write_dataset_view(self, tables: tuple[str, ...], tag: str) -> Path:
        view = self.path / DATASET_VIEW
        tmp = self.path / f".{DATASET_VIEW}-{tag}"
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
            swap_into_place(tmp, view, self.path / f".old{DATASET_VIEW}-{tag}", "dataset view")
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
        return view


def first_missing(path: Path) -> Path | None:
    """The topmost folder of ``path`` (itself or a parent) that does not exist yet."""
    missing = None
    for p in (path.absolute(), *path.absolute().parents):
        if p.exists():
            break
        missing = p
    return missing


def remove_created(top: Path, build_path: Path) -> None:
    """Remove a build folder this build created, where it holds no recording and nothing of anyone else's.

    Only dtdata's own entries (marker, caches, dataset view, locks, staging)
    are removed; the folders up to ``top`` go only when empty.
    """
    path = build_path.absolute()
    if not path.is_dir():
        return
    ours = {MARKER, LOCK_NAME, ".cache", "_dataset"}
    entries = list(path.iterdir())
    if any(e.name not in ours and not e.name.startswith(".") for e in entries):
        return  # a recording (or a file someone put there): keep everything
    for e in entries:
        if e.name in ours or e.name.startswith((".staging-", ".old", ".stage-", "._dataset")):
            if e.is_dir() and not e.is_symlink():
                shutil.rmtree(e, ignore_errors=True)
            else:
                e.unlink(missing_ok=True)
    for p in (path, *path.parents):
        try:
            p.rmdir()
        except OSError:
            return
        if p == top:
            return


def os_error_message(where_in_recipe: str, folder: Path, exc: OSError) -> str:
    """One line for a file system error while a flight was built: what, where, and that finished work is intact."""
    where = f" ({exc.filename})" if exc.filename else ""
    if exc.errno == errno.ENOSPC or "No space left on device" in str(exc):
        what = "the disk is full"
        todo = "free some space (or choose another --out) and run the build again: it builds only what is missing"
    else:
        what = exc.strerror or str(exc)
        todo = "fix the cause and run the build again: it builds only what is missing"
    return (
        f"{where_in_recipe}: {what}{where}; the recording was not written and "
        f"the recordings already finished in {folder} are intact. {todo.capitalize()}"
    )
