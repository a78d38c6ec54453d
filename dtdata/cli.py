"""The ``dtdata`` command line: a thin layer over the library.

One click group; each command lives in its own module under
:mod:`dtdata.commands` and is imported only when it runs (or when its help
is shown), so ``dtdata --help`` stays fast and light. Commands parse their
options, call the library and print the result. Errors raised by dtdata
become a one-line message on stderr and an exit code: 2 for recipe and
usage errors, 1 for data errors.

To add a command, write ``dtdata/commands/<name>.py`` with a click command
(or group) and add one line to :data:`COMMANDS`.
"""

from __future__ import annotations

import importlib
import logging

import click

from dtdata import __version__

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
}


class _LazyGroup(click.Group):
    """A click group whose commands are imported on first use."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        return list(COMMANDS)

    def get_command(self, ctx: click.Context, name: str) -> click.Command | None:
        target = COMMANDS.get(name)
        if target is None:
            return None
        module, attr = target.split(":")
        return getattr(importlib.import_module(module), attr)


@click.group(cls=_LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="dtdata")
@click.option("-v", "--verbose", count=True, help="More log output (repeat for debug).")
@click.option("-q", "--quiet", is_flag=True, help="Only errors; no progress.")
@click.pass_context
def main(ctx: click.Context, verbose: int, quiet: bool) -> None:
    """dtdata: vehicle trajectory datasets from hovering-drone traffic video.

    Write a recipe (see docs/recipe.md), run `dtdata build recipe.yaml`, and
    load the per-recording Parquet tables with pandas or `dtdata.load()`.
    """
    level = logging.ERROR if quiet else [logging.WARNING, logging.INFO, logging.DEBUG][min(verbose, 2)]
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")
    ctx.obj = {"quiet": quiet}


if __name__ == "__main__":  # pragma: no cover
    main()
