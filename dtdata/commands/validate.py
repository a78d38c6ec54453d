"""`dtdata validate`: check recordings against the schemas."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import click

from dtdata.commands._common import handle_errors


@click.command()
@click.argument("path", type=click.Path(exists=True, path_type=Path))
@click.option("--json", "json_out", type=click.Path(dir_okay=False, path_type=Path), help="Also write the report as JSON.")
@click.option("--limit", type=click.IntRange(min=1), default=200, show_default=True, help="Most failures printed.")
@click.pass_context
@handle_errors
def validate(ctx: click.Context, path: Path, json_out: Path | None, limit: int) -> None:
    """Check a recording or dataset folder against dtdata's schemas.

    Prints every failure (table, column, row, rule); exits 0 when all
    checks hold and 1 otherwise.
    """
    from dtdata.validation import validate_path

    report = validate_path(path)
    if json_out is not None:
        json_out.write_text(json.dumps(report.to_dict(), indent=2) + "\n")
    if not ctx.obj["quiet"] or not report.ok:
        click.echo(report.to_text(limit=limit))
    sys.exit(0 if report.ok else 1)
