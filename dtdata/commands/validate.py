"""`dtdata validate`: check dtdata builds and highD, inD or NGSIM drops."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import click

from dtdata.commands._common import check_output_file, handle_errors, write_output_file

#: The layouts of ``--format``; the same as :data:`dtdata.validation.engine.FORMATS`
#: (kept here so that ``--help`` does not import the engine).
FORMATS = ("dtdata", "highd", "ind", "ngsim")


@click.command()
@click.argument("path", type=click.Path(exists=True, path_type=Path))
@click.option(
    "--format",
    "fmt",
    type=click.Choice(FORMATS),
    default="dtdata",
    show_default=True,
    help="Layout of PATH: a dtdata build, or a highD, inD or NGSIM folder (see docs/validation.md).",
)
@click.option(
    "--json",
    "json_out",
    type=click.Path(dir_okay=False, allow_dash=True, path_type=Path),
    help="Also write the report as JSON to this file; '-' prints JSON instead of text.",
)
@click.option("--strict", is_flag=True, help="Exit 1 on warnings too (acceleration, jerk, overlaps, column case).")
@click.option("--limit", type=click.IntRange(min=1), default=200, show_default=True, help="Most failures printed.")
@click.pass_context
@handle_errors
def validate(ctx: click.Context, path: Path, fmt: str, json_out: Path | None, strict: bool, limit: int) -> None:
    """Check a recording, a build or a third-party drop.

    Checks exactly what PATH names (a highD or inD file: that recording; a
    folder: the recordings in it) and prints which files it read, then every
    failure (file or table, column, row, reason code). Exits 1 when any
    error is found; warnings alone exit 0 (1 with --strict).
    """
    from dtdata.validation.engine import validate_path

    to_file = json_out is not None and str(json_out) != "-"
    if to_file:
        check_output_file(json_out, "--json")  # before the work, not after it
    report = validate_path(path, fmt)
    passed = report.count == 0 if strict else report.ok
    if json_out is not None:
        text = json.dumps(report.to_dict(), indent=2) + "\n"
        if not to_file:
            click.echo(text, nl=False)
            sys.exit(0 if passed else 1)
        write_output_file(json_out, text, "--json")
    if not ctx.obj["quiet"] or not passed:
        click.echo(report.to_text(limit=limit))
    sys.exit(0 if passed else 1)
