"""Pieces shared by the CLI commands: error handling, command groups that suggest names, progress output."""

from __future__ import annotations

import difflib
import functools
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import click

from dtdata.errors import DtdataError, OutputError, UsageError

__all__ = ["handle_errors", "ProgressPrinter", "progress_line", "SuggestingGroup", "OneLineUsageError", "unknown_command_message",
           "check_output_file", "write_output_file"]


def handle_errors(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Turn a DtdataError into a one-line message on stderr and its exit code.

    Ctrl-C and SIGTERM stop the command with one line and the shell's codes,
    130 and 143 (not click's "Aborted!" and 1); what the command writes is
    staged, so nothing half-written is kept.
    """

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        from dtdata.building.executor import Interrupted, signals_as_interrupts

        try:
            with signals_as_interrupts():
                return fn(*args, **kwargs)
        except KeyboardInterrupt as exc:
            stop = exc if isinstance(exc, Interrupted) else Interrupted()
            click.echo(f"Interrupted ({stop.signal_name}): stopped; nothing half-written was kept", err=True)
            sys.exit(stop.exit_code)
        except DtdataError as exc:
            message = str(exc).splitlines() or [type(exc).__name__]
            click.echo(f"Error: {message[0]}", err=True)
            for line in message[1:]:
                click.echo(f"  {line}", err=True)
            sys.exit(exc.exit_code)

    return wrapper


def check_output_file(path: Path, option: str) -> None:
    """Refuse, before any work, an output file whose folder is missing or is a file (exit 2).

    Example:
        >>> check_output_file(Path("/nonexistent/report.json"), "--json")
        Traceback (most recent call last):
        dtdata.errors.UsageError: --json /nonexistent/report.json: the folder /nonexistent does not exist; create it first
    """
    parent = path.parent if str(path.parent) else Path(".")
    if path.is_dir():
        raise UsageError(f"{option} {path}: is a folder; expected a file name")
    if parent.exists() and not parent.is_dir():
        raise UsageError(f"{option} {path}: {parent} is a file, not a folder")
    if not parent.exists():
        raise UsageError(f"{option} {path}: the folder {parent} does not exist; create it first")


def write_output_file(path: Path, text: str, option: str) -> None:
    """Write ``text`` to ``path`` through a temporary file beside it; a failure is one line (exit 1).

    Nothing is left half-written: the file is replaced whole or not at all.
    """
    from dtdata.building.output import write_text_atomic

    check_output_file(path, option)
    try:
        write_text_atomic(path, text)
    except OSError as exc:
        raise OutputError(f"{option} {path}: cannot write the file: {exc.strerror or exc}") from None


def unknown_command_message(name: str, known: list[str], where: str = "dtdata") -> str:
    """One line for a command name that does not exist, with the closest names (``difflib``).

    Example:
        >>> unknown_command_message("biuld", ["build", "synth", "validate"])
        "no such command 'biuld'; did you mean 'build'? (dtdata commands: build, synth, validate)"
    """
    close = difflib.get_close_matches(name, known, n=1, cutoff=0.6)
    hint = f"; did you mean {close[0]!r}?" if close else ""
    return f"no such command {name!r}{hint} ({where} commands: {', '.join(known)})"


class OneLineUsageError(click.ClickException):
    """A usage error shown as ``Error: <what is wrong>`` first, then where to find help; exit 2.

    Click prints its usage block before the error, so the first line a user
    reads says nothing about what went wrong.
    """

    exit_code = 2

    def __init__(self, message: str, ctx: click.Context | None = None) -> None:
        super().__init__(message)
        self.ctx = ctx

    @classmethod
    def of(cls, exc: click.UsageError) -> OneLineUsageError:
        """The same error, one line first."""
        out = cls(exc.format_message(), exc.ctx)
        out.exit_code = exc.exit_code
        return out

    def show(self, file: Any = None) -> None:
        click.echo(f"Error: {self.format_message()}", err=file is None, file=file)
        if self.ctx is not None:
            click.echo(f"Try '{self.ctx.command_path} --help' for help.", err=file is None, file=file)


class SuggestingGroup(click.Group):
    """A click group whose "no such command" error is one line that suggests the closest names.

    Click's own error starts with a usage block; a user who typed ``biuld``
    should see first what was wrong and what was meant.
    """

    def resolve_command(
        self, ctx: click.Context, args: list[str]
    ) -> tuple[str | None, click.Command | None, list[str]]:
        name = args[0]
        if self.get_command(ctx, name) is None and not ctx.resilient_parsing and not name.startswith("-"):
            where = ctx.command_path or "dtdata"
            raise OneLineUsageError(unknown_command_message(name, self.list_commands(ctx), where), ctx)
        return super().resolve_command(ctx, args)

    def make_context(self, *args: Any, **kwargs: Any) -> click.Context:
        try:
            return super().make_context(*args, **kwargs)
        except click.UsageError as exc:
            raise OneLineUsageError.of(exc) from None

    def invoke(self, ctx: click.Context) -> Any:
        try:
            return super().invoke(ctx)
        except click.UsageError as exc:
            raise OneLineUsageError.of(exc) from None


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
