"""The ``dtdata`` command line: a thin layer over the library.

One click group; each command lives in its own module under
:mod:`dtdata.commands` and is imported only when it runs (or when its help
is shown), so ``dtdata --help`` stays fast and light. Commands parse their
options, call the library and print the result. Errors raised by dtdata
become a one-line message on stderr and an exit code: 2 for recipe and
usage errors, 1 for data errors. ``-v`` and ``-q`` are accepted before the
command and after it (``dtdata build recipe.yaml -q``); a mistyped command
gets the closest name (``dtdata biuld``: "did you mean 'build'?").

To add a command, write ``dtdata/commands/<name>.py`` with a click command
(or group) and add one line to :data:`COMMANDS`.
"""

from __future__ import annotations

import importlib
import logging

import click

from dtdata import __version__
from dtdata.commands._common import SuggestingGroup

#: command name -> "module:attribute" of its click command, in help order.
COMMANDS: dict[str, str] = {
    "build": "dtdata.commands.build:build",
    "synth": "dtdata.commands.synth:synth",
    "validate": "dtdata.commands.validate:validate",
    "evaluate": "dtdata.commands.evaluate:evaluate",
    "calibrate": "dtdata.commands.calibrate:calibrate",
    "reference-frame": "dtdata.commands.reference_frame:reference_frame",
    "export": "dtdata.commands.export:export",
    "render": "dtdata.commands.render:render",
    "plot": "dtdata.commands.plot:plot",
    "report": "dtdata.commands.report:report",
    "detect": "dtdata.commands.detect:detect",
    "train-detector": "dtdata.commands.train_detector:train_detector",
}


def _log_level(verbose: int, quiet: bool) -> int:
    return logging.ERROR if quiet else [logging.WARNING, logging.INFO, logging.DEBUG][min(verbose, 2)]


def _later_verbose(ctx: click.Context, param: click.Parameter, value: int) -> None:
    """``-v`` given after the command: raise the log level set by the group."""
    state = ctx.find_root().obj
    if value and isinstance(state, dict):
        state["verbose"] = state.get("verbose", 0) + value
        logging.getLogger().setLevel(_log_level(state["verbose"], state.get("quiet", False)))


def _later_quiet(ctx: click.Context, param: click.Parameter, value: bool) -> None:
    """``-q`` given after the command: only errors, no progress."""
    state = ctx.find_root().obj
    if value and isinstance(state, dict):
        state["quiet"] = True
        logging.getLogger().setLevel(logging.ERROR)


def _with_logging_options(cmd: click.Command) -> click.Command:
    """Give a command (and a group's subcommands) the group's ``-v`` and ``-q``, once."""
    if getattr(cmd, "_dtdata_logging_options", False):
        return cmd
    names = {n for p in cmd.params for n in getattr(p, "opts", [])}
    if not names & {"-v", "--verbose"}:
        cmd.params.append(
            click.Option(["-v", "--verbose"], count=True, expose_value=False, callback=_later_verbose,
                         help="More log output (repeat for debug); also before the command.")
        )  # fmt: skip
    if not names & {"-q", "--quiet"}:
        cmd.params.append(
            click.Option(["-q", "--quiet"], is_flag=True, expose_value=False, callback=_later_quiet,
                         help="Only errors; no progress; also before the command.")
        )  # fmt: skip
    cmd._dtdata_logging_options = True  # type: ignore[attr-defined]
    if isinstance(cmd, click.Group):
        for sub in cmd.commands.values():
            _with_logging_options(sub)
    return cmd


class _LazyGroup(SuggestingGroup):
    """A click group whose commands are imported on first use."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        return list(COMMANDS)

    def get_command(self, ctx: click.Context, name: str) -> click.Command | None:
        target = COMMANDS.get(name)
        if target is None:
            return None
        module, attr = target.split(":")
        return _with_logging_options(getattr(importlib.import_module(module), attr))

    def main(self, *args: object, **kwargs: object) -> object:
        # "dtdata" in usage lines however it was started (python -c, python -m).
        kwargs.setdefault("prog_name", self.name)
        return super().main(*args, **kwargs)


@click.group(name="dtdata", cls=_LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="dtdata")
@click.option("-v", "--verbose", count=True, help="More log output (repeat for debug); also after the command.")
@click.option("-q", "--quiet", is_flag=True, help="Only errors; no progress; also after the command.")
@click.pass_context
def main(ctx: click.Context, verbose: int, quiet: bool) -> None:
    """dtdata: vehicle trajectory datasets from hovering-drone traffic video.

    Write a recipe (see docs/recipe.md), run `dtdata build recipe.yaml`, and
    load the per-recording Parquet tables with pandas or `dtdata.load()`.

    Exit codes: 0 success, 1 data error (unreadable input, failed
    calibration, invalid tables), 2 recipe or usage error, 130 Ctrl-C,
    143 SIGTERM.
    """
    logging.basicConfig(level=_log_level(verbose, quiet), format="%(levelname)s %(name)s: %(message)s")
    ctx.obj = {"quiet": quiet, "verbose": verbose}


if __name__ == "__main__":  # pragma: no cover
    main()
