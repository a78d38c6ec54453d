"""Pieces shared by the CLI commands: error handling and progress output."""

from __future__ import annotations

import functools
import sys
import time
from collections.abc import Callable
from typing import Any

import click

from dtdata.errors import DtdataError

__all__ = ["handle_errors", "ProgressPrinter"]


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


class ProgressPrinter:
    """Prints ``flight stage done/total fps`` lines to stderr, throttled."""

    def __init__(self, enabled: bool) -> None:
        self.enabled = enabled
        self._last = 0.0
        self._start: dict[tuple[str, str], float] = {}
        self._tty = sys.stderr.isatty()

    def __call__(self, flight: str, stage: str, done: int, total: int) -> None:
        if not self.enabled:
            return
        key = (flight, stage)
        now = time.perf_counter()
        t0 = self._start.setdefault(key, now)
        finished = total and done >= total
        if not finished and now - self._last < (0.2 if self._tty else 5.0):
            return
        self._last = now
        rate = done / (now - t0) if now > t0 else 0.0
        of = f"/{total}" if total else ""
        line = f"{flight}: {stage} {done}{of} frames, {rate:.1f} frames/s"
        if self._tty:
            click.echo(f"\r{line:<72}", err=True, nl=bool(finished))
        elif finished:
            click.echo(line, err=True)
