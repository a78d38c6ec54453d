"""Pieces shared by the CLI commands: error handling and progress output."""

from __future__ import annotations

import functools
import sys
import time
from collections.abc import Callable
from typing import Any

import click

from dtdata.errors import DtdataError

__all__ = ["handle_errors", "ProgressPrinter", "progress_line"]


def handle_errors(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Turn a DtdataError into a one-line message on stderr and its exit code."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except DtdataError as exc:
            message = str(exc).splitlines() or [type(exc).__name__]
            click.echo(f"Error: {message[0]}", err=True)
            for line in message[1:]:
                click.echo(f"  {line}", err=True)
            sys.exit(exc.exit_code)

    return wrapper


def progress_line(
    flight: str, stage: str, done: int, total: int, seconds: float, width: int = 24, unit: str = "frames"
) -> str:
    """One progress line: ``flight: stage [####----] done/total frames, N frames/s, ETA``.

    Example:
        >>> progress_line("f1", "render", 50, 100, 2.0, width=10)
        'f1: render [#####-----]  50/100 frames, 25.0 frames/s, 2 s left'
    """
    rate = done / seconds if seconds > 0 else 0.0
    if not total:
        return f"{flight}: {stage} {done} {unit}, {rate:.1f} {unit}/s"
    filled = int(width * min(done, total) / total)
    bar = "#" * filled + "-" * (width - filled)
    line = f"{flight}: {stage} [{bar}] {done:>{len(str(total))}}/{total} {unit}, {rate:.1f} {unit}/s"
    if done < total and rate > 0:
        line += f", {(total - done) / rate:.0f} s left"
    return line


class ProgressPrinter:
    """Draws a progress bar with frames per second on stderr, throttled.

    On a terminal the bar is redrawn in place; otherwise a line is printed
    every few seconds and when a stage finishes. ``enabled=False`` (``-q``)
    prints nothing.
    """

    def __init__(self, enabled: bool, unit: str = "frames") -> None:
        self.enabled = enabled
        self.unit = unit
        self._prev = time.perf_counter()
        self._last = 0.0
        self._start: dict[tuple[str, str], float] = {}
        self._tty = sys.stderr.isatty()

    def __call__(self, flight: str, stage: str, done: int, total: int) -> None:
        if not self.enabled:
            return
        key = (flight, stage)
        now = time.perf_counter()
        # A stage is timed from the previous call (the end of the stage before
        # it) or, for the first, from the start of the command.
        t0 = self._start.setdefault(key, self._prev)
        self._prev = now
        finished = total and done >= total
        if not finished and now - self._last < (0.2 if self._tty else 5.0):
            return
        self._last = now
        line = progress_line(flight, stage, done, total, now - t0, unit=self.unit)
        if self._tty:
            click.echo(f"\r{line:<96}", err=True, nl=bool(finished))
        else:
            click.echo(line, err=True)
