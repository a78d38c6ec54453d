"""Run the flights of a build: one after another, in a local process pool, or on Ray.

Every flight is an independent task that writes its own recording folder
(staged, then moved into place), so finished recordings stay intact when
another flight fails or the build is interrupted. A flight whose recording
already carries the same *flight key* (a hash of everything that decides
its tables: dtdata's version, the flight's settings, calibration, lanes,
time window and the content hash of its video) is up to date and skipped.

Example:
    >>> flight_key(recipe, recipe.flights[0])  # doctest: +SKIP
    '3f1c...'
"""

from __future__ import annotations

import concurrent.futures as cf
import dataclasses
import hashlib
import json
import multiprocessing as mp
import os
import queue
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from dtdata.errors import DtdataError, InputError, UsageError
from dtdata.resources import code_version

__all__ = ["EXECUTORS", "flight_key", "file_sha256", "default_jobs", "run_tasks", "recorded_key"]

EXECUTORS = ("local", "ray")

Progress = Callable[[str, str, int, int], None]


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


def flight_key(recipe: Any, flight: Any, cache_dir: Path | None = None) -> str:
    """Hash of everything that decides a flight's tables.

    Covers dtdata's version and source digest
    (:func:`dtdata.resources.code_version`), the dataset name, the flight as
    parsed from the recipe (settings, GCPs, lanes, ROI, time window, location, the
    synthetic block) and the content hash of its video and truth files. The
    position of the flight in the recipe and the recipe's path do not count.
    """
    d = _plain(flight)
    d.pop("index", None)
    for name in ("video", "truth"):
        p = getattr(flight, name, None)
        d[name] = None if p is None else {"name": Path(p).name, "sha256": file_sha256(Path(p), cache_dir)}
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


class _QueueProgress:
    """Progress callback for a worker process: forwards to the parent through a queue."""

    def __init__(self, q: Any) -> None:
        self.q = q

    def __call__(self, flight: str, stage: str, done: int, total: int) -> None:
        try:
            self.q.put_nowait((flight, stage, done, total))
        except Exception:  # noqa: BLE001 - progress must never break a build
            pass


def _limit_threads(n: int) -> None:
    import cv2

    cv2.setNumThreads(max(1, n))


def _worker(fn: Callable[..., Any], args: tuple, threads: int, q: Any) -> Any:
    _limit_threads(threads)
    return fn(*args, progress=_QueueProgress(q) if q is not None else None)


def run_tasks(
    fn: Callable[..., Any],
    tasks: Sequence[tuple[str, tuple]],
    jobs: int,
    executor: str = "local",
    address: str | None = None,
    progress: Progress | None = None,
) -> list[tuple[str, Any, BaseException | None]]:
    """Run ``fn(*args, progress=...)`` for every ``(flight id, args)`` task.

    Args:
        fn: A picklable, module-level function.
        tasks: The tasks, in recipe order.
        jobs: Processes (local) or concurrent tasks (ray); 1 runs in this process.
        executor: ``local`` or ``ray``.
        address: Ray cluster address (``ray`` only; default: start a local Ray).
        progress: Callback for progress reports from the tasks.

    Returns:
        ``(flight id, result, error)`` per task, in task order; a failed
        task has ``result`` None and its exception. Other tasks still run.
    """
    if executor not in EXECUTORS:
        raise UsageError(f"executor: unknown {executor!r}; available: {', '.join(EXECUTORS)}")
    if executor == "ray":
        return _run_ray(fn, tasks, jobs, address)
    if jobs <= 1 or len(tasks) <= 1:
        out = []
        for fid, args in tasks:
            try:
                out.append((fid, fn(*args, progress=progress), None))
            except DtdataError as exc:
                out.append((fid, None, exc))
        return out
    return _run_pool(fn, tasks, jobs, progress)


def _run_pool(
    fn: Callable[..., Any], tasks: Sequence[tuple[str, tuple]], jobs: int, progress: Progress | None
) -> list[tuple[str, Any, BaseException | None]]:
    ctx = mp.get_context("spawn")
    threads = max(1, (os.cpu_count() or 1) // jobs)
    with ctx.Manager() as manager:
        q = manager.Queue() if progress is not None else None
        with cf.ProcessPoolExecutor(max_workers=jobs, mp_context=ctx) as pool:
            futures = {pool.submit(_worker, fn, args, threads, q): fid for fid, args in tasks}
            pending = set(futures)
            while pending:
                done, pending = cf.wait(pending, timeout=0.2)
                _drain(q, progress)
            _drain(q, progress)
        out = []
        for f, fid in futures.items():
            exc = f.exception()
            out.append((fid, None if exc else f.result(), exc))
    order = {fid: i for i, (fid, _) in enumerate(tasks)}
    return sorted(out, key=lambda r: order[r[0]])


def _drain(q: Any, progress: Progress | None) -> None:
    if q is None or progress is None:
        return
    while True:
        try:
            item = q.get_nowait()
        except (queue.Empty, OSError, EOFError):
            return
        progress(*item)


def _run_ray(
    fn: Callable[..., Any], tasks: Sequence[tuple[str, tuple]], jobs: int, address: str | None
) -> list[tuple[str, Any, BaseException | None]]:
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
    try:
        remote = ray.remote(num_cpus=1, max_retries=0)(_ray_task)
        refs = [(fid, remote.remote(fn, args)) for fid, args in tasks]
        out = []
        for fid, ref in refs:
            try:
                out.append((fid, ray.get(ref), None))
            except Exception as exc:  # noqa: BLE001
                cause = getattr(exc, "cause", None)
                out.append((fid, None, cause if isinstance(cause, BaseException) else exc))
        return out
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
