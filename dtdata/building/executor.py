"""Run the flights of a build: one after another, in a local process pool, or on Ray.

Every flight is an independent task that writes its own recording folder
(staged, then moved into place), so finished recordings stay intact when
another flight fails or the build is interrupted. A flight whose recording
already carries the same *flight key* (a hash of everything that decides
its tables: dtdata's version, the flight's settings, calibration, lanes,
time window and the content hash of every file the recipe names for it)
is up to date and skipped.

Failures are handled alike in one process and in a pool: a flight that
fails (with a dtdata error or a bug) is reported, and the other flights
still run. An interruption (Ctrl-C, SIGTERM) is not a failure: queued
flights never start, running ones are stopped and their staging removed,
and :class:`Interrupted` names the flights that had finished. Pool
workers die with their parent: each watches the parent process (and, on
Linux, asks the kernel for a signal when it dies), so a build killed with
``kill -9`` leaves no worker writing into its folder.

Example:
    >>> flight_key(recipe, recipe.flights[0])  # doctest: +SKIP
    '3f1c...'
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import multiprocessing as mp
import os
import pickle
import queue
import signal
import sys
import threading
import time
import traceback
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

from dtdata.errors import DtdataError, InputError, UsageError
from dtdata.resources import code_version

__all__ = [
    "EXECUTORS",
    "Interrupted",
    "WorkerDied",
    "flight_key",
    "flight_files",
    "files_digest",
    "file_sha256",
    "default_jobs",
    "run_tasks",
    "recorded_key",
    "signals_as_interrupts",
]

EXECUTORS = ("local", "ray")

Progress = Callable[[str, str, int, int], None]
Outcome = tuple[str, Any, BaseException | None]

#: Seconds a stopped worker gets to remove its staging folder before it is killed.
STOP_GRACE_S = 10.0
#: How often a worker checks that its parent still runs.
PARENT_POLL_S = 0.25


class Interrupted(KeyboardInterrupt):
    """A build stopped by a signal: SIGINT (Ctrl-C) or SIGTERM.

    A subclass of :class:`KeyboardInterrupt`, so code that stops on Ctrl-C
    stops on SIGTERM alike. ``exit_code`` is the shell's 128 + signal
    number (130 for SIGINT, 143 for SIGTERM); ``finished`` names the flights
    whose recordings were finished (and kept) before the stop, ``pending``
    the flights still to build, ``folder`` the build folder (where known).
    """

    def __init__(
        self,
        signum: int = signal.SIGINT,
        finished: Sequence[str] = (),
        pending: Sequence[str] = (),
        folder: Path | None = None,
    ) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = int(signum)
        self.finished = tuple(finished)
        self.pending = tuple(pending)
        self.folder = folder

    @property
    def exit_code(self) -> int:
        """128 + the signal number, as a shell reports a process stopped by it."""
        return 128 + self.signum

    @property
    def signal_name(self) -> str:
        """``SIGINT`` or ``SIGTERM``."""
        return signal.Signals(self.signum).name


class WorkerDied(DtdataError):
    """A worker process died while it built a flight (killed, out of memory, a crash in native code)."""


def _raise_interrupted(signum: int, frame: Any) -> None:
    raise Interrupted(signum)


def _stop_worker(signum: int, frame: Any) -> None:
    """A worker's SIGTERM: stop once; a second signal must not break the clean-up of the first."""
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    raise Interrupted(signum)


@contextlib.contextmanager
def signals_as_interrupts() -> Iterator[None]:
    """Turn SIGTERM into :class:`Interrupted` while the block runs (in the main thread only).

    SIGTERM then stops a build as Ctrl-C does: running flights are stopped,
    their staging folders removed, finished recordings kept.

    Example:
        >>> with signals_as_interrupts():  # doctest: +SKIP
        ...     dtdata.build("recipe.yaml")
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.signal(signal.SIGTERM, _raise_interrupted)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


@contextlib.contextmanager
def _sigint_ignored() -> Iterator[None]:
    """Ignore SIGINT while workers start: they inherit the ignoring, so Ctrl-C reaches only the parent."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


def default_jobs(num_flights: int) -> int:
    """One process per core, never more than there are flights."""
    return max(1, min(num_flights, os.cpu_count() or 1))


def file_sha256(path: Path, cache_dir: Path | None = None) -> str:
    """SHA-256 of a file's content, remembered by (path, size, mtime) under ``cache_dir``."""
    st = path.stat()
    memo = None
    tag = f"{path.resolve()}|{st.st_size}|{st.st_mtime_ns}"
    if cache_dir is not None:
        memo = cache_dir / "file-hashes.json"
        try:
            known = json.loads(memo.read_text())
        except (OSError, ValueError):
            known = {}
        if tag in known:
            return str(known[tag])
    h = hashlib.sha256()
    with path.open("rb") as f:
        for chunk in iter(lambda: f.read(1 << 22), b""):
            h.update(chunk)
    digest = h.hexdigest()
    if memo is not None:
        try:
            known = json.loads(memo.read_text()) if memo.is_file() else {}
        except (OSError, ValueError):
            known = {}
        known[tag] = digest
        memo.parent.mkdir(parents=True, exist_ok=True)
        tmp = memo.with_name(f".{memo.name}.{os.getpid()}.tmp")
        tmp.write_text(json.dumps(known, indent=0))
        os.replace(tmp, memo)
    return digest


def _plain(value: Any) -> Any:
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {k: _plain(v) for k, v in dataclasses.asdict(value).items()}
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, Path):
        return str(value)
    return value



#: Recipe fields that name a file as a string, and the setting under which each is used.
_FILE_SETTINGS = (
    (("settings", "detector", "path"), ("settings", "detector", "name"), "file"),
    (("settings", "detector", "model"), ("settings", "detector", "name"), "onnx"),
    (("settings", "tracker", "reid_model"), ("settings", "tracker", "name"), "deepsort"),
)


def _get(value: Any, where: Sequence[str]) -> Any:
    for name in where:
        value = getattr(value, name, None)
    return value


def _paths_in(value: Any, where: tuple) -> Iterator[tuple[tuple, Path]]:
    if isinstance(value, Path):
        yield where, value
    elif dataclasses.is_dataclass(value) and not isinstance(value, type):
        for f in dataclasses.fields(value):
            yield from _paths_in(getattr(value, f.name), (*where, f.name))
    elif isinstance(value, dict):
        for k, v in value.items():
            yield from _paths_in(v, (*where, str(k)))
    elif isinstance(value, list | tuple):
        for i, v in enumerate(value):
            yield from _paths_in(v, (*where, i))


def flight_files(flight: Any) -> dict[str, Path]:
    """Every file the recipe names for a flight, by recipe field (``video``, ``detector.path``, ...).

    The video and truth files, imported tracks, the detections file of
    ``detector: {name: file}``, the ``onnx`` detector's model, the
    ``deepsort`` tracker's re-identification model, and any other path the
    parsed flight holds. A synthetic flight's rendered video is not among them (its
    ``synthetic`` block is part of the flight key).

    Example:
        >>> flight_files(recipe.flights[0])  # doctest: +SKIP
        {'video': PosixPath('clip.mp4'), 'detector.path': PosixPath('dets.txt')}
    """
    found: dict[tuple, Path] = dict(_paths_in(flight, ()))
    for where, user, name in _FILE_SETTINGS:
        value = _get(flight, where)
        if isinstance(value, str) and value and _get(flight, user) == name:
            found[where] = Path(value)
    return {".".join(str(p) for p in (w[1:] if w[0] == "settings" else w)): p for w, p in sorted(found.items(), key=str)}


def _content_sha256(path: Path, cache_dir: Path | None) -> str | None:
    """SHA-256 of a file, or of a folder's files (names and contents: a YOLO or CVAT export); None if missing."""
    if path.is_file():
        return file_sha256(path, cache_dir)
    if not path.is_dir():
        return None
    h = hashlib.sha256()
    for p in sorted(q for q in path.rglob("*") if q.is_file()):
        h.update(f"{p.relative_to(path).as_posix()}\0{file_sha256(p, cache_dir)}\n".encode())
    return h.hexdigest()


def files_digest(files: dict[str, Path], cache_dir: Path | None = None) -> dict[str, Any]:
    """Name and SHA-256 of each file or folder (None for one that does not exist), by recipe field."""
    return {field: {"name": p.name, "sha256": _content_sha256(p, cache_dir)} for field, p in files.items()}


def _set_in(d: dict, where: Sequence[str], value: Any) -> None:
    for name in where[:-1]:
        d = d.get(name) if isinstance(d.get(name), dict) else {}
    if where and where[-1] in d:
        d[where[-1]] = value


def flight_key(recipe: Any, flight: Any, cache_dir: Path | None = None) -> str:
    """Hash of everything that decides a flight's tables.

    Covers dtdata's version and source digest
    (:func:`dtdata.resources.code_version`), the dataset name, the flight as
    parsed from the recipe (settings, GCPs, lanes, ROI, time window, location, the
    synthetic block) and the content hash of every file the recipe names
    for it (:func:`flight_files`: video, truth, imported tracks or
    detections, models). Files count by name and content, not by where they
    lie: the position of the flight in the recipe, the recipe's path and the
    folders of its files do not count.
    """
    d = _plain(flight)
    d.pop("index", None)
    files = files_digest(flight_files(flight), cache_dir)
    for field, entry in files.items():
        where = field.split(".")
        _set_in(d, where if where[0] in d else ["settings", *where], entry)
    for name in ("video", "truth"):
        d.setdefault(name, None)
    d["files"] = files
    blob = json.dumps({"dtdata": code_version(), "dataset": recipe.name, "flight": d}, sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()


def recorded_key(recording: Path) -> str | None:
    """The flight key stored in a finished recording's manifest, if any."""
    try:
        manifest = json.loads((recording / "manifest.json").read_text())
    except (OSError, ValueError):
        return None
    if not all((recording / f"{t}.parquet").is_file() for t in ("tracks", "tracksMeta", "recordingMeta")):
        return None
    key = manifest.get("flightKey")
    return str(key) if key else None


def _limit_threads(n: int) -> None:
    import cv2

    cv2.setNumThreads(max(1, n))


def run_tasks(
    fn: Callable[..., Any],
    tasks: Sequence[tuple[str, tuple]],
    jobs: int,
    executor: str = "local",
    address: str | None = None,
    progress: Progress | None = None,
) -> list[Outcome]:
    """Run ``fn(*args, progress=...)`` for every ``(flight id, args)`` task.

    In this process, in a pool and on Ray alike, a task that raises (a
    :class:`~dtdata.errors.DtdataError` or any other exception) is reported
    as that task's error and the other tasks still run.

    Args:
        fn: A picklable, module-level function.
        tasks: The tasks, in recipe order.
        jobs: Processes (local) or concurrent tasks (ray); 1 runs in this process.
        executor: ``local`` or ``ray``.
        address: Ray cluster address (``ray`` only; default: start a local Ray).
        progress: Callback for progress reports from the tasks.

    Returns:
        ``(flight id, result, error)`` per task, in task order; a failed
        task has ``result`` None and its exception.

    Raises:
        Interrupted: Ctrl-C or SIGTERM (see :func:`signals_as_interrupts`):
            no further task starts, running ones are stopped; it names the
            tasks that had finished.
    """
    if executor not in EXECUTORS:
        raise UsageError(f"executor: unknown {executor!r}; available: {', '.join(EXECUTORS)}")
    if executor == "ray":
        return _run_ray(fn, tasks, jobs, address)
    if jobs <= 1 or len(tasks) <= 1:
        return _run_here(fn, tasks, progress)
    return _run_pool(fn, tasks, jobs, progress)


def _interrupted(exc: KeyboardInterrupt, tasks: Sequence[tuple[str, tuple]], done: dict[int, Outcome]) -> Interrupted:
    finished = [o[0] for i, o in sorted(done.items()) if o[2] is None]
    pending = [fid for i, (fid, _) in enumerate(tasks) if i not in done or done[i][2] is not None]
    return Interrupted(getattr(exc, "signum", signal.SIGINT), finished, pending)


def _run_here(fn: Callable[..., Any], tasks: Sequence[tuple[str, tuple]], progress: Progress | None) -> list[Outcome]:
    done: dict[int, Outcome] = {}
    try:
        for i, (fid, args) in enumerate(tasks):
            try:
                done[i] = (fid, fn(*args, progress=progress), None)
            except Exception as exc:  # noqa: BLE001 - reported per task, as the pool does
                done[i] = (fid, None, exc)
    except KeyboardInterrupt as exc:
        raise _interrupted(exc, tasks, done) from None
    return [done[i] for i in range(len(tasks))]


# -- the local pool -----------------------------------------------------------------


class _RemoteTraceback(Exception):
    """The traceback of an exception raised in a worker process."""

    def __init__(self, tb: str) -> None:
        super().__init__(tb)

    def __str__(self) -> str:
        return f'\n"""\n{self.args[0]}"""'


def _die_with_parent(parent_pid: int) -> None:
    """Stop this worker when the build that started it dies, however it dies."""
    kernel_watch = False
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            kernel_watch = libc.prctl(1, signal.SIGTERM) == 0  # PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(PARENT_POLL_S)
        # Orphaned: stop cleanly (the SIGTERM handler removes the staging; on Linux the
        # kernel has sent it already), then for good.
        if not kernel_watch:
            with contextlib.suppress(OSError):
                os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(3.0)
        os._exit(128 + signal.SIGTERM)

    threading.Thread(target=watch, name="dtdata-parent-watch", daemon=True).start()
    if os.getppid() != parent_pid:  # died before the watch began
        os._exit(128 + signal.SIGTERM)


class _QueueProgress:
    """Progress callback for a worker process: forwards to the parent through a queue."""

    def __init__(self, q: Any) -> None:
        self.q = q

    def __call__(self, flight: str, stage: str, done: int, total: int) -> None:
        try:
            self.q.put_nowait(("progress", flight, stage, done, total))
        except Exception:  # noqa: BLE001 - progress must never break a build
            pass


def _portable(exc: BaseException) -> tuple[BaseException, str]:
    """An exception that survives pickling (or a RuntimeError naming it), and its traceback text."""
    text = "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))
    try:
        pickle.loads(pickle.dumps(exc))
    except Exception:  # noqa: BLE001 - any exception may refuse pickling
        exc = RuntimeError(f"{type(exc).__name__}: {exc}")
    return exc, text


def _pool_worker(
    fn: Callable[..., Any], todo: Any, results: Any, stop: Any, threads: int, parent_pid: int, slot: int
) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        signal.signal(signal.SIGTERM, _stop_worker)
        _die_with_parent(parent_pid)
        _limit_threads(threads)
        while not stop.is_set():
            item = todo.get()
            if item is None:
                break
            index, fid, args = item
            results.put(("start", slot, index))
            try:
                msg = ("done", slot, index, fn(*args, progress=_QueueProgress(results)), None, "")
            except Exception as exc:  # noqa: BLE001 - reported to the parent
                err, text = _portable(exc)
                msg = ("done", slot, index, None, err, text)
            results.put(msg)
    except KeyboardInterrupt:
        # Stopped by the parent, or orphaned: the flight's staging is removed by now.
        # Do not wait to flush messages that no one may read.
        results.cancel_join_thread()


def _how_it_died(code: int | None) -> str:
    if code is not None and code < 0:
        try:
            name = signal.Signals(-code).name
        except ValueError:
            name = f"signal {-code}"
        hint = "; out of memory? try fewer --jobs" if -code == signal.SIGKILL else ""
        return f"killed by {name}{hint}"
    return f"exit code {code}"


class _Pool:
    """Spawned worker processes that take tasks from a queue, and their bookkeeping in the parent."""

    def __init__(self, fn: Callable[..., Any], tasks: Sequence[tuple[str, tuple]], jobs: int, progress: Progress | None):
        self.ctx = mp.get_context("spawn")
        self.fn, self.tasks, self.progress = fn, tasks, progress
        self.threads = max(1, (os.cpu_count() or 1) // jobs)
        self.todo, self.results, self.stop = self.ctx.Queue(), self.ctx.Queue(), self.ctx.Event()
        for i, (fid, args) in enumerate(tasks):
            self.todo.put((i, fid, args))
        self.jobs = min(jobs, len(tasks))
        for _ in range(self.jobs):
            self.todo.put(None)
        self.workers: dict[int, Any] = {}
        self.running: dict[int, int] = {}  # worker slot -> task index
        self.done: dict[int, Outcome] = {}
        self.spare = len(tasks)  # replacements for workers that die
        self.next_slot = 0

    def start(self, slot: int) -> None:
        self.next_slot = max(slot + 1, self.next_slot)
        p = self.ctx.Process(
            target=_pool_worker,
            args=(self.fn, self.todo, self.results, self.stop, self.threads, os.getpid(), slot),
            name=f"dtdata-worker-{slot}",
        )
        with _sigint_ignored():
            p.start()
        self.workers[slot] = p

    def handle(self, msg: tuple) -> None:
        kind = msg[0]
        if kind == "progress":
            if self.progress is not None:
                self.progress(*msg[1:])
        elif kind == "start":
            self.running[msg[1]] = msg[2]
        elif kind == "done":
            _, slot, index, res, exc, text = msg
            self.running.pop(slot, None)
            if exc is not None and not isinstance(exc, DtdataError) and text:
                exc.__cause__ = _RemoteTraceback(text)
            self.done[index] = (self.tasks[index][0], res, exc)

    def drain(self, timeout: float = 0.0) -> bool:
        """Handle the messages waiting (the first waiting up to ``timeout``); False when there were none."""
        got = False
        while True:
            try:
                msg = self.results.get(timeout=timeout) if timeout and not got else self.results.get_nowait()
            except queue.Empty:
                return got
            except Exception:  # noqa: BLE001 - a pipe broken by a signal or a dead worker
                time.sleep(0.05)
                return got
            got = True
            self.handle(msg)

    def check_workers(self) -> None:
        """Report the flight of a worker that died, and start another worker for the rest."""
        for slot, p in list(self.workers.items()):
            if p.exitcode is None:
                continue
            del self.workers[slot]
            if slot in self.running:
                self.drain()  # its last messages may still be in the pipe
            index = self.running.pop(slot, None)
            if index is not None and index not in self.done:
                fid = self.tasks[index][0]
                self.done[index] = (fid, None, WorkerDied(
                    f"{fid}: the process building this flight died ({_how_it_died(p.exitcode)}); "
                    "the other flights went on, and a new build builds this one again"
                ))
            if p.exitcode != 0 and self.spare > 0 and len(self.done) < len(self.tasks):
                self.spare -= 1
                self.start(self.next_slot)
        if not self.workers and len(self.done) < len(self.tasks):
            for i, (fid, _) in enumerate(self.tasks):
                if i not in self.done:
                    self.done[i] = (fid, None, WorkerDied(f"{fid}: not built: every worker process died"))

    def run(self) -> list[Outcome]:
        for slot in range(self.jobs):
            self.start(slot)
        while len(self.done) < len(self.tasks):
            if not self.drain(timeout=0.2):
                self.check_workers()
        return [self.done[i] for i in range(len(self.tasks))]

    def stop_workers(self) -> None:
        """Stop every worker: SIGTERM (each removes its staging), then SIGKILL after the grace time."""
        self.stop.set()
        for p in self.workers.values():
            if p.exitcode is None:
                with contextlib.suppress(OSError):
                    os.kill(p.pid, signal.SIGTERM)
        deadline = time.monotonic() + STOP_GRACE_S
        while time.monotonic() < deadline and any(p.exitcode is None for p in self.workers.values()):
            self.drain(timeout=0.1)
        self.drain()

    def close(self) -> None:
        """Kill what still runs and reap every worker; never wait on queues no one reads."""
        for p in self.workers.values():
            if p.exitcode is None:
                with contextlib.suppress(OSError):
                    p.kill()
        for p in self.workers.values():
            p.join(timeout=5.0)
        for q in (self.todo, self.results):
            q.cancel_join_thread()
            q.close()


def _run_pool(
    fn: Callable[..., Any], tasks: Sequence[tuple[str, tuple]], jobs: int, progress: Progress | None
) -> list[Outcome]:
    pool = _Pool(fn, tasks, jobs, progress)
    try:
        try:
            out = pool.run()
        except KeyboardInterrupt as exc:
            try:
                pool.stop_workers()
            except KeyboardInterrupt:  # a second Ctrl-C: stop without waiting
                pass
            raise _interrupted(exc, tasks, pool.done) from None
        # Every task is done; the workers read their end marks and leave.
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline and any(p.exitcode is None for p in pool.workers.values()):
            pool.drain(timeout=0.1)
        return out
    finally:
        pool.close()


# -- Ray ------------------------------------------------------------------------------


def _run_ray(
    fn: Callable[..., Any], tasks: Sequence[tuple[str, tuple]], jobs: int, address: str | None
) -> list[Outcome]:
    try:
        import ray
    except ImportError:
        raise UsageError(
            "executor 'ray' needs the ray extra: pip install 'dtdata[ray]'"
        ) from None
    if address:
        _check_reachable(address)
    started = False
    if not ray.is_initialized():
        try:
            if address:
                ray.init(address=address, log_to_driver=False, include_dashboard=False)
            else:
                ray.init(num_cpus=max(1, jobs), log_to_driver=False, include_dashboard=False)
        except Exception as exc:  # noqa: BLE001 - ray raises several kinds
            where = f"at {address}" if address else "locally"
            raise InputError(f"ray: cannot start or reach a Ray cluster {where}: {exc}") from None
        started = True
    done: dict[int, Outcome] = {}
    try:
        remote = ray.remote(num_cpus=1, max_retries=0)(_ray_task)
        refs = [(fid, remote.remote(fn, args)) for fid, args in tasks]
        try:
            for i, (fid, ref) in enumerate(refs):
                try:
                    done[i] = (fid, ray.get(ref), None)
                except Exception as exc:  # noqa: BLE001
                    cause = getattr(exc, "cause", None)
                    done[i] = (fid, None, cause if isinstance(cause, BaseException) else exc)
        except KeyboardInterrupt as exc:
            for _, ref in refs:
                with contextlib.suppress(Exception):
                    ray.cancel(ref, force=True)
            raise _interrupted(exc, tasks, done) from None
        return [done[i] for i in range(len(tasks))]
    finally:
        if started:
            ray.shutdown()


def _check_reachable(address: str, timeout_s: float = 5.0) -> None:
    """Fail fast, naming the address, when a Ray head does not answer (Ray itself retries for minutes)."""
    import socket

    hostport = address.split("://", 1)[-1]
    if hostport in ("auto", "local") or ":" not in hostport:
        return
    host, _, port = hostport.rpartition(":")
    try:
        with socket.create_connection((host, int(port)), timeout=timeout_s):
            pass
    except (OSError, ValueError) as exc:
        raise InputError(
            f"ray: no Ray cluster answers at {address} ({exc}); expected HOST:PORT of a running head node"
        ) from None


def _ray_task(fn: Callable[..., Any], args: tuple) -> Any:
    _limit_threads(1)
    return fn(*args, progress=None)


#: What each file a recipe may name is, for messages.
FILE_ROLES = {
    "truth": "ground truth file",
    "tracks.path": "tracks file",
    "detector.path": "detections file",
    "detector.model": "ONNX model",
    "tracker.reid_model": "re-identification model",
    "georeference.orthophoto": "orthophoto",
}


def check_inputs(recipe: Any) -> None:
    """Every file the recipe names exists, each video opens and each flight's GCPs give a
    calibration, before anything is written.

    Raises:
        InputError: Naming the file and its recipe field.
        RecipeError, CalibrationError: A flight's GCPs (see
            :func:`dtdata.geometry.report.calibrate_flight`).
    """
    from dtdata.geometry.report import calibrate_flight
    from dtdata.video.decode import probe

    sizes: dict[str, tuple[int, int]] = {}
    for f in recipe.flights:
        for name, path in flight_files(f).items():
            if name == "video":
                info = probe(path)
                sizes[f.id] = (info.width, info.height)
            elif not path.exists():
                what = FILE_ROLES.get(name, "file")
                raise InputError(f"{path}: {what} of {f.field_path}.{name} not found")
    # The GCPs of every flight with a video are fitted now, so a poor fit of a later flight
    # stops the build before an earlier one is built (a synthetic flight's come with its render).
    from dtdata.stages.source import georeferenced

    for f in recipe.flights:
        if f.id in sizes and f.video is not None and f.georeference is not None:
            f = georeferenced(f, f.video)  # GCPs from the orthophoto
        if f.id in sizes and f.gcps:
            calibrate_flight(f, sizes[f.id], log_warnings=False)
