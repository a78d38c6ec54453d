"""A lock file in a build folder, so that two builds never write the same folder at once.

The lock is ``<build>/.dtdata-lock``, a small JSON file naming the process
that holds it: pid, host, the process's start time (where the system tells
it) and when the lock was taken. A second build into the folder is refused
with an :class:`~dtdata.errors.OutputError` that names the holder. A lock
whose process is gone (a build killed with ``kill -9``, a machine that
rebooted) is *stale*: it is taken over, with a warning in the log. A lock
taken on another host cannot be checked from here and is always honoured.

Example:
    >>> with BuildLock(Path("build/demo")):  # doctest: +SKIP
    ...     ...  # write into build/demo
"""

from __future__ import annotations

import json
import logging
import os
import socket
import time
from pathlib import Path
from types import TracebackType
from typing import Any

from dtdata.errors import OutputError

__all__ = ["BuildLock", "LOCK_NAME"]

log = logging.getLogger(__name__)

LOCK_NAME = ".dtdata-lock"


def _process_start(pid: int) -> str | None:
    """The start time of a process in clock ticks since boot (Linux), or None where unknown."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    # The command name (field 2) may hold spaces and parentheses: split after its closing one.
    fields = stat.rpartition(")")[2].split()
    return fields[19] if len(fields) > 19 else None


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process: alive
        return True
    except OSError:
        return False
    return True


def _holder_alive(info: dict[str, Any]) -> bool | None:
    """Whether the lock's holder still runs: None where it cannot be told (another host)."""
    if info.get("host") != socket.gethostname():
        return None
    pid = info.get("pid")
    if not isinstance(pid, int) or pid <= 0 or not _alive(pid):
        return False
    started = info.get("processStart")
    now = _process_start(pid)
    # The pid was given to another process since (a reboot, a restarted container).
    return not (started is not None and now is not None and str(started) != now)


class BuildLock:
    """Exclusive right to write into a build folder, held while the context is open.

    Args:
        folder: The build folder (must exist).

    Raises:
        OutputError: Another live build holds the folder (naming its pid and
            host), or the lock file cannot be written.
    """

    def __init__(self, folder: str | Path) -> None:
        self.path = Path(folder) / LOCK_NAME
        self._held = False

    def _mine(self) -> dict[str, Any]:
        return {
            "pid": os.getpid(),
            "host": socket.gethostname(),
            "processStart": _process_start(os.getpid()),
            "since": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        }

    def _create(self) -> bool:
        """Create the lock file; False where it exists already."""
        try:
            fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        except FileExistsError:
            return False
        except OSError as exc:
            raise OutputError(f"{self.path}: cannot create the build lock: {exc.strerror}") from None
        with os.fdopen(fd, "w") as f:
            f.write(json.dumps(self._mine()) + "\n")
        return True

    def _read(self) -> dict[str, Any] | None:
        try:
            info = json.loads(self.path.read_text())
        except FileNotFoundError:
            return None
        except (OSError, ValueError):
            return {}
        return info if isinstance(info, dict) else {}

    def acquire(self) -> None:
        """Take the lock, taking over a stale one."""
        for _ in range(3):
            if self._create():
                self._held = True
                return
            info = self._read()
            if info is None:  # released meanwhile
                continue
            alive = _holder_alive(info) if info else False
            pid, host, since = info.get("pid", "?"), info.get("host", "?"), info.get("since", "?")
            if alive is None or alive:
                where = "on this machine" if alive else f"on host {host}"
                raise OutputError(
                    f"{self.path}: another build (pid {pid} {where}, since {since}) is writing into "
                    f"{self.path.parent}; wait for it to finish, or choose another --out "
                    f"(if no such build runs any more, delete {self.path})"
                )
            log.warning(
                "%s: lock of pid %s on %s (since %s) is stale, that build no longer runs; taken over",
                self.path, pid, host, since,
            )
            try:
                self.path.unlink()
            except FileNotFoundError:
                pass
            except OSError as exc:
                raise OutputError(f"{self.path}: cannot remove the stale build lock: {exc.strerror}") from None
        raise OutputError(f"{self.path}: cannot take the build lock (another build keeps taking it)")

    def release(self) -> None:
        """Give the lock back (only a lock this object holds)."""
        if not self._held:
            return
        self._held = False
        info = self._read()
        if info and info.get("pid") == os.getpid() and info.get("host") == socket.gethostname():
            try:
                self.path.unlink()
            except OSError:
                log.warning("%s: cannot remove the build lock; the next build takes it over", self.path)

    def __enter__(self) -> BuildLock:
        self.acquire()
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.release()
