"""Interrupting a build: Ctrl-C, SIGTERM and kill -9 of a --jobs 2 build, and failures alike in one process and in a pool.

The builds are of two small synthetic flights (320x180, 2 s at 10 fps),
run as a user runs them: ``dtdata build`` in a subprocess, signalled while
its workers build. Linux only (the tests read /proc for the workers).
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

import dtdata
from dtdata.building.executor import Interrupted, run_tasks, signals_as_interrupts
from tests.conftest import write_recipe

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")

TABLES = ("tracks", "tracksMeta", "recordingMeta", "frames")
FLIGHTS = ("f1", "f2")


def _recipe(root: Path, out: str) -> Path:
    synth = {"altitude": 50, "view": "top-down", "resolution": "320x180", "seconds": 2, "fps": 10}
    flights = [{"id": f, "synthetic": {**synth, "density": "moderate", "seed": i}} for i, f in enumerate(FLIGHTS, 1)]
    return write_recipe(root, {"dataset": {"name": "stops", "output": out}, "flights": flights}, f"{out}.yaml")


def _tables(folder: Path) -> dict[str, bytes]:
    return {f"{r}/{t}": (folder / r / f"{t}.parquet").read_bytes() for r in FLIGHTS for t in TABLES}


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """An uninterrupted build, in this process."""
    root = tmp_path_factory.mktemp("stops")
    return dtdata.build(_recipe(root, "reference"), jobs=1).output


def _prepared(reference: Path, root: Path, out: str) -> Path:
    """A recipe whose build folder already holds the renders of the reference (so only the build is timed)."""
    shutil.copytree(reference / ".cache" / "synth", root / out / ".cache" / "synth")
    shutil.copy2(reference / ".dtdata-build.json", root / out / ".dtdata-build.json")
    return _recipe(root, out)


def _stat(pid: int) -> list[str] | None:
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return text.rpartition(")")[2].split()


def _children(pid: int) -> list[int]:
    out = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            st = _stat(int(entry.name))
            if st is not None and st[1] == str(pid):
                out.append(int(entry.name))
    return out


def _alive(pid: int) -> bool:
    st = _stat(pid)
    return st is not None and st[0] != "Z"  # a zombie has exited


def _workers(pid: int) -> list[int]:
    found = []
    for c in _children(pid):
        try:
            cmd = Path(f"/proc/{c}/cmdline").read_bytes()
        except OSError:
            continue
        if b"multiprocessing-fork" in cmd:
            found.append(c)
    return found


def _wait_gone(pids: list[int], seconds: float = 5.0) -> None:
    """Every process of ``pids`` has exited within ``seconds``."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline and any(_alive(p) for p in pids):
        time.sleep(0.05)
    assert not [p for p in pids if _alive(p)], f"children of the build still run after {seconds} s"


def _start_build(recipe: Path) -> tuple[subprocess.Popen, list[int]]:
    """``dtdata build --jobs 2`` in a subprocess (a session of its own, as a terminal gives), once both workers run."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "dtdata.cli", "-q", "build", str(recipe), "--jobs", "2"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and len(_workers(proc.pid)) < 2 and proc.poll() is None:
        time.sleep(0.05)
    workers = _workers(proc.pid)
    assert len(workers) == 2, f"no two workers: {proc.poll()}"
    time.sleep(1.5)  # inside their flights
    assert proc.poll() is None, "the build finished before it could be interrupted"
    return proc, workers


def _reap(proc: subprocess.Popen, pids: list[int]) -> None:
    for p in pids:
        if _alive(p):
            os.kill(p, signal.SIGKILL)
    if proc.poll() is None:
        proc.kill()
    proc.communicate()


def test_kill_9_of_a_parallel_build_leaves_no_worker_and_the_rerun_gives_the_same_tables(
    reference: Path, tmp_path: Path
) -> None:
    recipe = _prepared(reference, tmp_path, "killed")
    proc, workers = _start_build(recipe)
    children = _children(proc.pid)
    try:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        _wait_gone(children)
    finally:
        _reap(proc, children)
    out = tmp_path / "killed"
    assert (out / ".dtdata-lock").is_file()  # stale: taken over by the next build
    dtdata.build(recipe, jobs=1)
    assert _tables(out) == _tables(reference)
    assert not (out / ".dtdata-lock").exists()
    assert not [p.name for p in out.iterdir() if p.name.startswith((".staging", ".old"))]


@pytest.mark.parametrize("signum, code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)], ids=["sigterm", "ctrl-c"])
def test_a_stopped_parallel_build_exits_cleanly_and_the_rerun_gives_the_same_tables(
    reference: Path, tmp_path: Path, signum: int, code: int
) -> None:
    recipe = _prepared(reference, tmp_path, "stopped")
    proc, workers = _start_build(recipe)
    children = _children(proc.pid)
    try:
        if signum == signal.SIGINT:
            os.killpg(proc.pid, signal.SIGINT)  # Ctrl-C reaches every process of the terminal's group
        else:
            proc.send_signal(signal.SIGTERM)  # as `kill PID`, a service manager or a batch system sends it
        _, err = proc.communicate(timeout=30)
        assert proc.returncode == code, err
        _wait_gone(children)
    finally:
        _reap(proc, children)
    assert "Traceback" not in err, err
    assert err.splitlines()[-1].startswith(f"Interrupted ({signal.Signals(signum).name}): "), err
    out = tmp_path / "stopped"
    assert not (out / ".dtdata-lock").exists()
    assert not [p.name for p in out.iterdir() if p.name.startswith((".staging", ".old"))]
    dtdata.build(recipe, jobs=1)
    assert _tables(out) == _tables(reference)


# -- the executor alone: tasks that sleep, fail or mark that they ran --------------------------


def _task(action: str, where: str, progress: object = None) -> str:
    Path(where, f"started-{action}").write_text("")
    if action == "sleep":
        time.sleep(60)
    if action == "bug":
        raise ValueError("a bug in this flight")
    return action


def test_a_failure_is_reported_the_same_in_one_process_and_in_a_pool(tmp_path: Path) -> None:
    tasks = [("a", ("ok", str(tmp_path))), ("b", ("bug", str(tmp_path))), ("c", ("ok", str(tmp_path)))]
    for jobs in (1, 2):
        out = run_tasks(_task, tasks, jobs=jobs)
        assert [(fid, res) for fid, res, _ in out] == [("a", "ok"), ("b", None), ("c", "ok")], jobs
        assert isinstance(out[1][2], ValueError) and "a bug in this flight" in str(out[1][2])


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["ctrl-c", "sigterm"])
def test_an_interrupt_stops_running_tasks_and_never_starts_queued_ones(tmp_path: Path, signum: int) -> None:
    tasks = [("a", ("sleep", str(tmp_path))), ("b", ("sleep", str(tmp_path))), ("c", ("ok", str(tmp_path)))]

    def interrupt_when_both_run() -> None:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not (tmp_path / "started-sleep").exists():
            time.sleep(0.05)
        time.sleep(0.5)
        os.kill(os.getpid(), signum)

    threading.Thread(target=interrupt_when_both_run, daemon=True).start()
    t0 = time.monotonic()
    with signals_as_interrupts(), pytest.raises(Interrupted) as stop:
        run_tasks(_task, tasks, jobs=2)
    assert stop.value.signum == signum and stop.value.exit_code == 128 + signum
    assert stop.value.finished == () and stop.value.pending == ("a", "b", "c")
    assert not (tmp_path / "started-ok").exists(), "a queued task started after the interrupt"
    assert time.monotonic() - t0 < 45, "the running tasks were waited for"


def test_a_bug_in_one_flight_of_a_serial_build_still_builds_the_others(
    reference: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from dtdata import pipeline

    real = pipeline._build_flight

    def build_flight(recipe, flight, *args, **kwargs):  # noqa: ANN001, ANN002, ANN003, ANN202
        if flight.id == "f1":
            raise ZeroDivisionError("a bug")
        return real(recipe, flight, *args, **kwargs)

    monkeypatch.setattr(pipeline, "_build_flight", build_flight)
    recipe = _prepared(reference, tmp_path, "bug")
    with pytest.raises(ZeroDivisionError):
        dtdata.build(recipe, jobs=1)
    out = tmp_path / "bug"
    assert not (out / "f1").exists() and (out / "f2" / "tracks.parquet").read_bytes() == (
        reference / "f2" / "tracks.parquet"
    ).read_bytes()
    # The dataset view was written, with the flight that was built.
    assert sorted(p.name for p in (out / "_dataset" / "tracks").iterdir()) == ["recording=f2"]


@pytest.mark.parametrize(("sig", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_other_commands_stop_on_a_signal_with_the_shells_exit_code(tmp_path: Path, sig: int, code: int) -> None:
    # Not only build: synth stopped mid-render says so in one line and leaves no half-made flight.
    out = tmp_path / "flight"
    proc = subprocess.Popen(
        [sys.executable, "-m", "dtdata.cli", "synth", "--seconds", "60", "--resolution", "320x180", "--out", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    deadline = time.time() + 60
    while not (out.exists() and any(out.iterdir())) and time.time() < deadline and proc.poll() is None:
        time.sleep(0.1)
    assert proc.poll() is None, proc.communicate()
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == code, err
    assert "Traceback" not in err and err.strip().splitlines()[-1].startswith(f"Interrupted ({signal.Signals(sig).name})")
    assert not (out / "video.mp4").exists() and not (out / "recipe.yaml").exists()
