"""`dtdata evaluate`: compare a build with ground truth."""

from __future__ import annotations

import json
from pathlib import Path

import click

from dtdata.commands._common import handle_errors


@click.group()
def evaluate() -> None:
    """Compare a build with ground truth."""


@evaluate.command("kinematics")
@click.argument("recording", type=click.Path(exists=True, file_okay=False, path_type=Path))
@click.option("--truth", type=click.Path(exists=True, dir_okay=False, path_type=Path), help="truth.parquet from `dtdata synth`; default: the one the manifest names.")
@click.option("--max-distance", type=click.FloatRange(min=0, min_open=True), default=2.0, show_default=True, help="Largest ground distance (m) at which a row matches a true vehicle.")
@click.option("--json", "json_out", type=click.Path(dir_okay=False, path_type=Path), help="Also write the metrics as JSON.")
@handle_errors
def evaluate_kinematics(recording: Path, truth: Path | None, max_distance: float, json_out: Path | None) -> None:
    """Position, speed and heading errors of RECORDING against exact truth."""
    from dtdata.evaluate import evaluate_kinematics as run

    result = run(recording, truth, max_distance_m=max_distance)
    if json_out is not None:
        json_out.write_text(json.dumps(result, indent=2) + "\n")
    width = max(len(k) for k in result)
    for k, v in result.items():
        click.echo(f"{k:<{width}}  {v:.4f}" if isinstance(v, float) else f"{k:<{width}}  {v}")
