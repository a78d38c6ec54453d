"""NGSIM drops: trajectory CSV files (or the original headerless text files), one vehicle-frame per line.

Checks every column against NGSIM's layout (feet, 10 Hz frames, 0 for "no
neighbour", 9999.99 for a stopped ``Time_Headway``), column names with case
ignored (``column-case`` warning), ``Total_Frames`` and ``Global_Time``
against the rows, ``v_length`` per vehicle, the neighbours and the physical
plausibility of the motion.

Example:
    >>> validate_ngsim(Path("/nonexistent")).by_rule()
    {'missing-table': 1}
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from dtdata.dataset import plausibility
from dtdata.validation.checks import (
    check_unit,
    first_row_per_track,
    neighbour_frame,
    numbers,
    numbers_or_nan,
)
from dtdata.validation.columns import Spec, check_unique, first_line, read_csv_checked
from dtdata.validation.report import Failure, Report
from dtdata.validation.schema import MAX_ROWS

__all__ = ["NGSIM", "NGSIM_HEADERLESS", "FEET", "inputs", "validate_ngsim"]

#: Metres per foot.
FEET = 0.3048

NGSIM: list[Spec] = [
    Spec("Vehicle_ID", "integer", minimum=0),
    Spec("Frame_ID", "integer", minimum=0),
    Spec("Total_Frames", "integer", minimum=1),
    Spec("Global_Time", "integer", unit="ms", minimum=0),
    Spec("Local_X", unit="ft"),
    Spec("Local_Y", unit="ft"),
    Spec("Global_X", unit="ft"),
    Spec("Global_Y", unit="ft"),
    Spec("v_length", unit="ft", minimum=0),
    Spec("v_Width", unit="ft", minimum=0),
    Spec("v_Class", "integer", allowed=(0, 1, 2, 3)),
    Spec("v_Vel", unit="ft/s", minimum=0, maximum=300),
    Spec("v_Acc", unit="ft/s^2"),
    Spec("Lane_ID", "integer", minimum=0, sentinels=(0,)),
    *(
        Spec(n, "integer", minimum=0, required=False, nullable=True)
        for n in ("O_Zone", "D_Zone", "Int_ID", "Section_ID", "Direction", "Movement")
    ),
    Spec("Preceding", "integer", minimum=0, sentinels=(0,)),
    Spec("Following", "integer", minimum=0, sentinels=(0,)),
    Spec("Space_Headway", unit="ft", minimum=0, sentinels=(0,)),
    Spec("Time_Headway", unit="s", minimum=0, sentinels=(0, 9999.99)),
    Spec("Location", "string", required=False, nullable=True),
]



def inputs(path: Path) -> list[Path]:
    """The files :func:`validate_ngsim` reads: the file named, or a folder's ``.csv`` files (else its ``.txt``).

    Example:
        >>> inputs(Path("/nonexistent"))
        []
    """
    if path.is_file():
        return [path]
    if path.is_dir():
        return sorted(path.glob("*.csv")) or sorted(path.glob("*.txt"))
    return []


def validate_ngsim(path: Path, *, max_rows: int = MAX_ROWS) -> Report:
    """Validate an NGSIM drop: a CSV file, or every ``.csv`` of a folder (else every ``.txt``).

    Args:
        path: The file or folder.
        max_rows: Failing rows listed per (file, column, rule); the rest are counted.

    Returns:
        A :class:`~dtdata.validation.report.Report` whose tables are file names.

    Example:
        >>> validate_ngsim(Path("/nonexistent")).by_rule()
        {'missing-table': 1}
    """
    report = Report(max_rows)
    files = inputs(path)
    if not files:
        report.add(Failure("recording", None, None, "missing-table", f"{path}: no NGSIM .csv file found"))
        return report
    for f in files:
        _ngsim_file(report, f)
    return report


#: Columns of the original headerless NGSIM text files (18 per line, whitespace-separated).
NGSIM_HEADERLESS = (
    "Vehicle_ID", "Frame_ID", "Total_Frames", "Global_Time", "Local_X", "Local_Y", "Global_X",
    "Global_Y", "v_length", "v_Width", "v_Class", "v_Vel", "v_Acc", "Lane_ID", "Preceding",
    "Following", "Space_Headway", "Time_Headway",
)  # fmt: skip


def _ngsim_layout(path: Path) -> tuple[Sequence[str] | None, str]:
    """(column names for a headerless file or None, separator), from the first line."""
    try:
        with path.open("r", encoding="utf-8", errors="replace") as fh:
            first = fh.readline()
    except OSError:
        return None, ","
    sep = "," if "," in first else r"\s+"
    if any(ch.isalpha() for ch in first):
        return None, sep
    n = len(first.split(",")) if sep == "," else len(first.split())
    return (NGSIM_HEADERLESS if n == len(NGSIM_HEADERLESS) else None), sep


def _ngsim_file(report: Report, path: Path) -> None:
    label = path.name
    names, sep = _ngsim_layout(path)
    df = read_csv_checked(report, path, label, NGSIM, ignore_case=True, names=names, sep=sep)
    if df is None:
        return
    line0 = first_line(df)
    check_unique(report, label, df, ("Vehicle_ID", "Frame_ID"))
    vid, fid = numbers(df, "Vehicle_ID"), numbers(df, "Frame_ID")
    if vid is None or fid is None:
        return
    total = numbers(df, "Total_Frames")
    if total is not None:
        counts = pd.Series(vid).map(pd.Series(vid).value_counts()).to_numpy(float)
        bad = np.flatnonzero(np.isfinite(total) & np.isfinite(vid) & (total != counts))
        first = first_row_per_track(bad, vid)
        report.add_rows(
            label, "Total_Frames", "count-mismatch", first,
            lambda i: f"vehicle {vid[first[i]]:g}: Total_Frames = {total[first[i]]:g} but the file has "
            f"{counts[first[i]]:g} rows for it",
        )  # fmt: skip
    gt = numbers(df, "Global_Time")
    if gt is not None:
        offset = gt - fid * 100.0
        ok = np.isfinite(offset)
        if ok.any():
            ref = float(np.median(offset[ok]))
            rows = np.flatnonzero(ok & (np.abs(offset - ref) > 1.0))
            report.add_rows(
                label, "Global_Time", "time-mismatch", rows,
                lambda i: f"Global_Time = {gt[rows[i]]:g} ms (line {rows[i] + line0}) is off the 100 ms per Frame_ID "
                f"clock by {offset[rows[i]] - ref:g} ms",
            )  # fmt: skip
    length = numbers(df, "v_length")
    if length is not None and vid is not None:
        per_vehicle = pd.Series(length).groupby(vid).median().to_numpy(float)
        check_unit(report, label, "v_length", per_vehicle, "ft")
    if length is not None:
        per = pd.DataFrame({"v": vid, "L": length}).groupby("v")["L"]
        spread = (per.transform("max") - per.transform("min")).to_numpy(float)
        bad = np.flatnonzero(np.isfinite(spread) & (spread > 0.1))
        first = first_row_per_track(bad, vid)
        report.add_rows(
            label, "v_length", "size-mismatch", first,
            lambda i: f"vehicle {vid[first[i]]:g}: v_length varies by {spread[first[i]]:g} ft along its track",
        )  # fmt: skip
    pre, spacing = numbers(df, "Preceding"), numbers(df, "Space_Headway")
    if pre is not None and spacing is not None:
        rows = np.flatnonzero((pre == 0) & np.isfinite(spacing) & (spacing != 0))
        report.add_rows(
            label, "Space_Headway", "sentinel", rows,
            lambda i: f"Space_Headway = {spacing[rows[i]]:g} ft (line {rows[i] + line0}) but Preceding = 0 (none)",
        )  # fmt: skip
    neighbours = {"preceding": "Preceding", "following": "Following"}
    nb = neighbour_frame(df, "Vehicle_ID", "Frame_ID", neighbours, zero_is_none=True)
    plausibility.check_neighbours(report, label, nb, neighbours)
    gx, gy = numbers(df, "Global_X"), numbers(df, "Global_Y")
    if gx is None or gy is None:
        return
    c = pd.DataFrame(
        {
            "row": np.arange(len(df)),
            "trackId": vid,
            "frame": fid,
            "time": fid / 10.0,
            "x": gx * FEET,
            "y": gy * FEET,
        }
    )
    if "v_Vel" in df:
        c["speed"] = numbers_or_nan(df, "v_Vel") * FEET
    if "v_Acc" in df:
        c["ax"], c["ay"] = numbers_or_nan(df, "v_Acc") * FEET, 0.0
    c = c[np.isfinite(c.trackId) & np.isfinite(c.frame) & np.isfinite(c.x) & np.isfinite(c.y)]
    plausibility.check_motion(report, label, c, speed_column="v_Vel", acceleration_column="v_Acc")
