"""Validation of data drops: dtdata builds and highD, inD and NGSIM folders.

:func:`validate_drop` checks, without stopping at the first problem and
without raising on bad input:

1. per column: presence, type (a non-numeric cell is a ``type`` failure at
   its row), unit-implied ranges and the format's sentinels;
2. across tables: unique ids, row counts against ``numFrames``, frame
   ranges, class counts, sizes that agree between tracks and tracksMeta,
   neighbour ids that exist and preceding/following that agree;
3. physical plausibility (:mod:`dtdata.dataset.plausibility`): speed against the
   derivative of position, acceleration and jerk bounds, overlapping
   vehicles.

Failures name the file (``table``), column and 0-based data row (line
``row + 2`` of a CSV with a header). Reason codes are listed in
``docs/validation.md``.

Example:
    >>> report = validate_drop("../shared/data/highd_fixture", "highd")  # doctest: +SKIP
    >>> report.by_rule()["count-mismatch"]  # doctest: +SKIP
    2
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq

from dtdata.dataset import plausibility
from dtdata.validation.engine import MAX_ROWS, Failure, Report, validate_path, validate_tables
from dtdata.validation.schema import TABLES, columns, schema_version

logger = logging.getLogger(__name__)

__all__ = ["validate_drop", "FORMATS", "Spec"]

FORMATS = ("dtdata", "highd", "ind", "ngsim")
FEET = 0.3048


@dataclass(frozen=True)
class Spec:
    """One column of an external format.

    Attributes:
        name: Column name as the format spells it.
        kind: ``integer``, ``number`` or ``string``.
        unit: Unit of the values, for messages.
        minimum, maximum: Allowed range (sentinels exempt).
        sentinels: Values that mean "none" (0 for a missing neighbour, -1 ...).
        allowed: Allowed values, if restricted.
        required: Whether the column must be present.
        nullable: Whether an empty cell is allowed.
        exclusive_minimum: Whether ``minimum`` itself is excluded.
    """

    name: str
    kind: str = "number"
    unit: str = ""
    minimum: float | None = None
    maximum: float | None = None
    sentinels: tuple[float, ...] = ()
    allowed: tuple[str | int, ...] | None = None
    required: bool = True
    nullable: bool = False
    exclusive_minimum: bool = False


def _ids(*names: str) -> list[Spec]:
    return [Spec(n, "integer", minimum=0, sentinels=(0,)) for n in names]


_DAYS = ("Mon", "Tue", "Wed", "Thu", "Fri", "Sat", "Sun")
_NEIGHBOURS = (
    "precedingId", "followingId", "leftPrecedingId", "leftAlongsideId", "leftFollowingId",
    "rightPrecedingId", "rightAlongsideId", "rightFollowingId",
)  # fmt: skip

HIGHD: dict[str, list[Spec]] = {
    "tracks": [
        Spec("frame", "integer", minimum=1),
        Spec("id", "integer", minimum=1),
        Spec("x", unit="m"),
        Spec("y", unit="m"),
        Spec("width", unit="m", minimum=0),
        Spec("height", unit="m", minimum=0),
        Spec("xVelocity", unit="m/s", minimum=-100, maximum=100),
        Spec("yVelocity", unit="m/s", minimum=-100, maximum=100),
        Spec("xAcceleration", unit="m/s^2"),
        Spec("yAcceleration", unit="m/s^2"),
        Spec("frontSightDistance", unit="m", minimum=0),
        Spec("backSightDistance", unit="m", minimum=0),
        Spec("dhw", unit="m", minimum=0, sentinels=(0,)),
        Spec("thw", unit="s", minimum=0, sentinels=(0,)),
        Spec("ttc", unit="s", sentinels=(0,)),
        Spec("precedingXVelocity", unit="m/s", sentinels=(0,)),
        *_ids(*_NEIGHBOURS),
        Spec("laneId", "integer", minimum=0, sentinels=(0,)),
    ],
    "tracksMeta": [
        Spec("id", "integer", minimum=1),
        Spec("width", unit="m", minimum=0),
        Spec("height", unit="m", minimum=0),
        Spec("initialFrame", "integer", minimum=1),
        Spec("finalFrame", "integer", minimum=1),
        Spec("numFrames", "integer", minimum=1),
        Spec("class", "string", allowed=("Car", "Truck", "Van", "Bus", "Motorcycle", "Bicycle", "Person", "Unknown")),
        Spec("drivingDirection", "integer", allowed=(1, 2)),
        Spec("traveledDistance", unit="m", minimum=0),
        Spec("minXVelocity", unit="m/s", minimum=0),
        Spec("maxXVelocity", unit="m/s", minimum=0),
        Spec("meanXVelocity", unit="m/s", minimum=0),
        Spec("minDHW", unit="m", minimum=0, sentinels=(-1,)),
        Spec("minTHW", unit="s", minimum=0, sentinels=(-1,)),
        Spec("minTTC", unit="s", sentinels=(-1,)),
        Spec("numLaneChanges", "integer", minimum=0),
    ],
    "recordingMeta": [
        Spec("id", "integer", minimum=1),
        Spec("frameRate", unit="Hz", minimum=0, exclusive_minimum=True),
        Spec("locationId", "string", nullable=True),
        Spec("speedLimit", unit="m/s", minimum=0, sentinels=(-1,)),
        Spec("month", "string", nullable=True),
        Spec("weekDay", "string", allowed=_DAYS, nullable=True),
        Spec("startTime", "string", nullable=True),
        Spec("duration", unit="s", minimum=0),
        Spec("totalDrivenDistance", unit="m", minimum=0),
        Spec("totalDrivenTime", unit="s", minimum=0),
        Spec("numVehicles", "integer", minimum=0),
        Spec("numCars", "integer", minimum=0),
        Spec("numTrucks", "integer", minimum=0),
        Spec("upperLaneMarkings", "string", nullable=True),
        Spec("lowerLaneMarkings", "string", nullable=True),
    ],
}

IND: dict[str, list[Spec]] = {
    "tracks": [
        Spec("recordingId", "integer", minimum=0),
        Spec("trackId", "integer", minimum=0),
        Spec("frame", "integer", minimum=0),
        Spec("trackLifetime", "integer", minimum=0),
        Spec("xCenter", unit="m"),
        Spec("yCenter", unit="m"),
        Spec("heading", unit="deg", minimum=0, maximum=360),
        Spec("width", unit="m", minimum=0, nullable=True),
        Spec("length", unit="m", minimum=0, nullable=True),
        *(Spec(n, unit="m/s") for n in ("xVelocity", "yVelocity")),
        *(Spec(n, unit="m/s^2") for n in ("xAcceleration", "yAcceleration")),
        *(Spec(n, unit="m/s") for n in ("lonVelocity", "latVelocity")),
        *(Spec(n, unit="m/s^2") for n in ("lonAcceleration", "latAcceleration")),
    ],
    "tracksMeta": [
        Spec("recordingId", "integer", minimum=0),
        Spec("trackId", "integer", minimum=0),
        Spec("initialFrame", "integer", minimum=0),
        Spec("finalFrame", "integer", minimum=0),
        Spec("numFrames", "integer", minimum=1),
        Spec("width", unit="m", minimum=0, nullable=True),
        Spec("length", unit="m", minimum=0, nullable=True),
        Spec(
            "class",
            "string",
            allowed=("car", "van", "truck", "bus", "truck_bus", "trailer", "motorcycle", "bicycle", "pedestrian", "unknown"),
        ),
    ],
    "recordingMeta": [
        Spec("recordingId", "integer", minimum=0),
        Spec("locationId", "string", nullable=True),
        Spec("frameRate", unit="Hz", minimum=0, exclusive_minimum=True),
        Spec("speedLimit", unit="m/s", minimum=0, sentinels=(-1,)),
        Spec("weekday", "string", nullable=True),
        Spec("startTime", "integer", minimum=0, maximum=23, sentinels=(-1,)),
        Spec("duration", unit="s", minimum=0),
        Spec("numTracks", "integer", minimum=0),
        Spec("numVehicles", "integer", minimum=0),
        Spec("numVRUs", "integer", minimum=0),
        Spec("latLocation", unit="deg", minimum=-90, maximum=90),
        Spec("lonLocation", unit="deg", minimum=-180, maximum=180),
        Spec("xUtmOrigin", unit="m"),
        Spec("yUtmOrigin", unit="m"),
        Spec("orthoPxToMeter", unit="m/px", minimum=0, nullable=True),
    ],
}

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


# --------------------------------------------------------------------------- CSV columns


def read_csv_checked(
    report: Report,
    path: Path,
    label: str,
    specs: Sequence[Spec],
    *,
    ignore_case: bool = False,
    names: Sequence[str] | None = None,
    sep: str = ",",
) -> pd.DataFrame | None:
    """Read a CSV and check every column against its :class:`Spec`.

    Bad cells become NaN (numbers) or None (text) in the result; each is a
    failure at its row. Returns None when the file cannot be read at all.
    With ``names`` the file has no header line and rows start at line 1
    (``line row + 1`` in messages instead of ``row + 2``).
    """
    if not path.is_file():
        report.add(Failure(label, None, None, "missing-table", f"{path} not found"))
        return None
    try:
        raw = pd.read_csv(
            path,
            dtype=str,
            keep_default_na=False,
            skipinitialspace=True,
            header=None if names is not None else "infer",
            names=list(names) if names is not None else None,
            sep=sep,
            engine="python" if sep != "," else "c",
        )
    except (ValueError, OSError, UnicodeDecodeError) as exc:
        report.add(Failure(label, None, None, "unreadable", f"{path} cannot be read as CSV: {exc}"))
        return None
    by_name = {s.name: s for s in specs}
    lower = {s.name.lower(): s.name for s in specs}
    rename = {}
    for name in raw.columns:
        stripped = str(name).strip()
        if stripped in by_name:
            rename[name] = stripped
        elif ignore_case and stripped.lower() in lower:
            canon = lower[stripped.lower()]
            rename[name] = canon
            report.add(
                Failure(label, str(name), None, "column-case", f"column {name!r} read as {canon!r} (case differs)")
            )
        else:
            report.add(Failure(label, str(name), None, "extra-column", f"column {name!r} is not a known column"))
    raw = raw.rename(columns=rename)
    first = 1 if names is not None else 2
    out: dict[str, pd.Series] = {}
    for spec in specs:
        if spec.name not in raw.columns:
            if spec.required:
                report.add(
                    Failure(label, spec.name, None, "missing-column", f"column {spec.name!r} ({spec.kind}) is missing")
                )
            continue
        col = raw[spec.name]
        if isinstance(col, pd.DataFrame):  # the name appears twice
            report.add(Failure(label, spec.name, None, "extra-column", f"column {spec.name!r} appears more than once"))
            col = col.iloc[:, 0]
        out[spec.name] = _check_column(report, label, spec, col.str.strip(), first)
    result = pd.DataFrame(out, index=raw.index)
    result.attrs["first_line"] = first
    return result


def _check_column(report: Report, label: str, spec: Spec, text: pd.Series, first: int = 2) -> pd.Series:
    """Check one column; ``first`` is the file line of row 0 (2 below a header)."""
    name = spec.name
    empty = (text == "").to_numpy()
    if not spec.nullable:
        rows = np.flatnonzero(empty)
        report.add_rows(label, name, "null", rows, lambda i: f"{name} is empty (line {rows[i] + first})")
    if spec.kind == "string":
        values = text.where(~empty, None)
        if spec.allowed is not None:
            bad = np.flatnonzero(~empty & ~text.isin([str(a) for a in spec.allowed]).to_numpy())
            report.add_rows(
                label, name, "enum", bad,
                lambda i: f"{name} = {text.iloc[bad[i]]!r} (line {bad[i] + first}) is not one of: "
                + ", ".join(map(str, spec.allowed or ())),
            )  # fmt: skip
        return values
    values = pd.to_numeric(text.where(~empty, None), errors="coerce").to_numpy(dtype=float)
    bad_type = ~empty & ~np.isfinite(values)
    rows = np.flatnonzero(bad_type)
    report.add_rows(
        label, name, "type", rows,
        lambda i: f"{name} = {text.iloc[rows[i]]!r} (line {rows[i] + first}) is not a finite {spec.kind}",
    )  # fmt: skip
    values = np.where(bad_type, np.nan, values)
    ok = np.isfinite(values)
    if spec.kind == "integer":
        frac = ok & (np.trunc(np.where(ok, values, 0)) != values)
        rows2 = np.flatnonzero(frac)
        report.add_rows(
            label, name, "type", rows2,
            lambda i: f"{name} = {text.iloc[rows2[i]]} (line {rows2[i] + first}) is not an integer",
        )  # fmt: skip
        values = np.where(frac, np.nan, values)
        ok &= ~frac
    real = ok & ~np.isin(values, spec.sentinels)
    unit = f" {spec.unit}" if spec.unit else ""
    if spec.minimum is not None:
        low = real & ((values <= spec.minimum) if spec.exclusive_minimum else (values < spec.minimum))
        word = "not above" if spec.exclusive_minimum else "below"
        # Below a non-negative minimum in a column with sentinels: a wrong "none" marker.
        wrong_none = low & (values < 0) & bool(spec.sentinels) & (spec.minimum >= 0)
        rows3 = np.flatnonzero(low & ~wrong_none)
        report.add_rows(
            label, name, "minimum", rows3,
            lambda i: f"{name} = {values[rows3[i]]:g}{unit} (line {rows3[i] + first}) is {word} the minimum "
            f"{spec.minimum:g}",
        )  # fmt: skip
        rows3b = np.flatnonzero(wrong_none)
        marks = ", ".join(f"{v:g}" for v in spec.sentinels)
        report.add_rows(
            label, name, "sentinel", rows3b,
            lambda i: f"{name} = {values[rows3b[i]]:g}{unit} (line {rows3b[i] + first}) is neither a value >= "
            f"{spec.minimum:g} nor the format's 'none' marker ({marks})",
        )  # fmt: skip
    if spec.maximum is not None:
        rows4 = np.flatnonzero(real & (values > spec.maximum))
        report.add_rows(
            label, name, "maximum", rows4,
            lambda i: f"{name} = {values[rows4[i]]:g}{unit} (line {rows4[i] + first}) is above the maximum {spec.maximum:g}",
        )  # fmt: skip
    if spec.allowed is not None:
        rows5 = np.flatnonzero(ok & ~np.isin(values, np.array(spec.allowed, dtype=float)))
        report.add_rows(
            label, name, "enum", rows5,
            lambda i: f"{name} = {values[rows5[i]]:g} (line {rows5[i] + first}) is not one of: "
            + ", ".join(map(str, spec.allowed or ())),
        )  # fmt: skip
    return pd.Series(values, index=text.index)


# --------------------------------------------------------------------------- shared cross checks


def _num(df: pd.DataFrame | None, name: str) -> np.ndarray | None:
    if df is None or name not in df:
        return None
    return pd.to_numeric(df[name], errors="coerce").to_numpy(dtype=float)


def _nan(df: pd.DataFrame | None, name: str) -> np.ndarray:
    """A column as floats, all NaN when absent (for checks that skip missing values)."""
    v = _num(df, name)
    return np.full(0 if df is None else len(df), np.nan) if v is None else v


#: Plausible median vehicle length per unit, for the ``unit`` check: (low, high).
LENGTH_RANGE = {"m": (2.5, 20.0), "ft": (8.0, 65.0)}


def _check_unit(report: Report, label: str, column: str, values: np.ndarray | None, unit: str) -> None:
    """Warn when the median vehicle length does not fit ``unit`` (m or ft)."""
    if values is None:
        return
    v = values[np.isfinite(values) & (values > 0)]
    if v.size == 0:
        return
    median = float(np.median(v))
    lo, hi = LENGTH_RANGE[unit]
    if lo <= median <= hi:
        return
    other = "ft" if unit == "m" else "m"
    olo, ohi = LENGTH_RANGE[other]
    hint = f"; it fits {other}" if olo <= median <= ohi else ""
    report.add(
        Failure(
            label, column, None, "unit",
            f"median {column} = {median:.2f}, not a vehicle length in {unit} ({lo:g} to {hi:g}){hint}",
        )
    )  # fmt: skip


def _check_unique(report: Report, label: str, df: pd.DataFrame, key: Sequence[str]) -> None:
    if not all(k in df for k in key):
        return
    frame = df[list(key)]
    dup = np.flatnonzero(frame.duplicated(keep="first").to_numpy() & frame.notna().all(axis=1).to_numpy())
    report.add_rows(
        label,
        ",".join(key),
        "duplicate-key",
        dup,
        lambda i: f"duplicate ({', '.join(key)}) = ({', '.join(f'{v:g}' for v in frame.iloc[dup[i]])}) "
        f"at line {dup[i] + df.attrs.get('first_line', 2)}",
    )


def _check_tracks_meta(
    report: Report,
    labels: tuple[str, str],
    tracks: pd.DataFrame,
    meta: pd.DataFrame,
    *,
    tid: str,
    mid: str,
    frame: str,
    sizes: Sequence[tuple[str, str]] = (),
    lifetime: str | None = None,
) -> None:
    """Track ids in both tables; numFrames, initialFrame, finalFrame and sizes against the rows."""
    t_label, m_label = labels
    ids, frames = _num(tracks, tid), _num(tracks, frame)
    meta_ids = _num(meta, mid)
    if ids is None or meta_ids is None:
        return
    valid = np.isfinite(ids)
    rows = pd.DataFrame({"id": ids[valid], "row": np.flatnonzero(valid)})
    if frames is not None:
        rows["frame"] = frames[valid]
    g = rows.groupby("id")
    stats = pd.DataFrame({"n": g.size(), "first": g["row"].min()})
    if frames is not None:
        stats["fmin"], stats["fmax"] = g["frame"].min(), g["frame"].max()
    known = set(meta_ids[np.isfinite(meta_ids)].tolist())
    unknown = stats[~stats.index.isin(known)]
    u_id, u_first = unknown.index.to_numpy(), unknown["first"].to_numpy()
    report.add_rows(
        t_label, tid, "unknown-track", u_first,
        lambda i: f"{tid} {u_id[i]:g} (first at line {u_first[i] + 2}) is not in {m_label}",
    )  # fmt: skip
    missing = np.flatnonzero(np.isfinite(meta_ids) & ~np.isin(meta_ids, stats.index.to_numpy()))
    report.add_rows(
        m_label, mid, "missing-track", missing, lambda i: f"track {meta_ids[missing[i]]:g} has no rows in {t_label}"
    )
    matched = np.flatnonzero(np.isfinite(meta_ids) & np.isin(meta_ids, stats.index.to_numpy()))
    st = stats.reindex(meta_ids[matched])
    checks = [("numFrames", "n", "count-mismatch", "rows")]
    if frames is not None:
        checks += [("initialFrame", "fmin", "frame-range", "first frame"), ("finalFrame", "fmax", "frame-range", "last frame")]
    for column, stat, rule, what in checks:
        have = _num(meta, column)
        if have is None:
            continue
        want = st[stat].to_numpy(float)
        h = have[matched]
        off = np.flatnonzero(np.isfinite(h) & (h != want))
        bad, hv, wv = matched[off], h[off], want[off]
        report.add_rows(
            m_label, column, rule, bad,
            lambda i, column=column, what=what, bad=bad, hv=hv, wv=wv: (
                f"track {meta_ids[bad[i]]:g}: {column} = {hv[i]:g} but {t_label} has {wv[i]:g} as its "
                f"{what if what != 'rows' else 'number of rows'}"
            ),
        )  # fmt: skip
    for t_col, m_col in sizes:
        tv, mv = _num(tracks, t_col), _num(meta, m_col)
        if tv is None or mv is None:
            continue
        per_id = pd.Series(mv, index=meta_ids).groupby(level=0).first()
        expect = pd.Series(ids).map(per_id).to_numpy(float)
        diff = np.abs(tv - expect)
        off = np.isfinite(diff) & (diff > 0.01 + 1e-3 * np.abs(expect))
        first_off = pd.Series(np.flatnonzero(off), index=ids[off]).groupby(level=0).min().to_numpy()
        report.add_rows(
            t_label, t_col, "size-mismatch", first_off,
            lambda i, t_col=t_col, m_col=m_col, f=first_off, tv=tv, expect=expect: (
                f"track {ids[f[i]]:g}: {t_col} = {tv[f[i]]:g} at line {f[i] + 2} but {m_label}.{m_col} = "
                f"{expect[f[i]]:g}"
            ),
        )  # fmt: skip
    if lifetime is not None and frames is not None:
        lt = _num(tracks, lifetime)
        first = pd.Series(_num(meta, "initialFrame") if "initialFrame" in meta else np.nan, index=meta_ids)
        expect = pd.Series(ids).map(first.groupby(level=0).first()).to_numpy(float)
        if lt is not None:
            bad = np.flatnonzero(np.isfinite(lt) & np.isfinite(expect) & (lt != frames - expect))
            report.add_rows(
                t_label, lifetime, "frame-range", bad,
                lambda i: f"{lifetime} = {lt[bad[i]]:g} but frame - initialFrame = {frames[bad[i]] - expect[bad[i]]:g}",
            )  # fmt: skip


def _check_frames_vs_recording(
    report: Report, label: str, frames: np.ndarray | None, last_allowed: float | None, what: str, column: str = "frame"
) -> None:
    if frames is None or last_allowed is None or not np.isfinite(last_allowed):
        return
    rows = np.flatnonzero(np.isfinite(frames) & (frames > last_allowed))
    report.add_rows(
        label, column, "frame-range", rows,
        lambda i: f"{column} {frames[rows[i]]:g} (line {rows[i] + 2}) is past the recording's last frame "
        f"{last_allowed:g} ({what})",
    )  # fmt: skip


def _scalar(df: pd.DataFrame | None, name: str) -> float | None:
    v = _num(df, name)
    if v is None or v.size != 1 or not np.isfinite(v[0]):
        return None
    return float(v[0])


def _check_count(report: Report, label: str, column: str, stated: float | None, actual: int, what: str) -> None:
    if stated is not None and stated != actual:
        report.add(Failure(label, column, 0, "count-mismatch", f"{column} = {stated:g} but {what} = {actual}"))


def _one_row(report: Report, label: str, df: pd.DataFrame | None) -> bool:
    if df is None:
        return False
    if len(df) != 1:
        report.add(Failure(label, None, None, "count-mismatch", f"{label} has {len(df)} rows; expected exactly 1"))
        return False
    return True


def _neighbour_frame(tracks: pd.DataFrame, tid: str, frame: str, columns: dict[str, str]) -> pd.DataFrame:
    c = pd.DataFrame({"row": np.arange(len(tracks)), "trackId": _nan(tracks, tid), "frame": _nan(tracks, frame)})
    for kind, col in columns.items():
        v = _num(tracks, col)
        if v is not None:
            c[kind] = np.where(v > 0, v, np.nan)
    return c[np.isfinite(c.trackId) & np.isfinite(c.frame)].astype({"trackId": int, "frame": int})


# --------------------------------------------------------------------------- highD


def _find_prefixes(path: Path, suffix: str = "_tracks.csv") -> tuple[Path, list[str]]:
    """The folder holding ``NN_*.csv`` files (``path``, its folder, or the first one below it) and its prefixes."""
    if path.is_file():
        path = path.parent
    candidates = [path] if path.is_dir() else []
    if path.is_dir():
        candidates += sorted({p.parent for p in path.rglob(f"*{suffix[:-4]}*.csv")})
    for folder in candidates:
        names = {p.name for p in folder.glob("*_*.csv")}
        prefixes = sorted({n.split("_", 1)[0] for n in names if n.split("_", 1)[1] in _HIGHD_FILES})
        if prefixes:
            return folder, prefixes
    return path, []


_HIGHD_FILES = ("tracks.csv", "tracksMeta.csv", "recordingMeta.csv")


def _validate_highd(report: Report, path: Path) -> None:
    folder, prefixes = _find_prefixes(path)
    if not prefixes:
        report.add(
            Failure(
                "recording", None, None, "missing-table",
                f"{path}: no NN_tracks.csv, NN_tracksMeta.csv or NN_recordingMeta.csv files found",
            )
        )  # fmt: skip
        return
    for prefix in prefixes:
        _highd_recording(report, folder, prefix)


def _highd_recording(report: Report, folder: Path, prefix: str) -> None:
    labels = {t: f"{prefix}_{t}.csv" for t in ("tracks", "tracksMeta", "recordingMeta")}
    tr = read_csv_checked(report, folder / labels["tracks"], labels["tracks"], HIGHD["tracks"])
    tm = read_csv_checked(report, folder / labels["tracksMeta"], labels["tracksMeta"], HIGHD["tracksMeta"])
    rm = read_csv_checked(report, folder / labels["recordingMeta"], labels["recordingMeta"], HIGHD["recordingMeta"])
    L = labels["tracks"]
    if tr is not None:
        _check_unique(report, L, tr, ("id", "frame"))
    if tm is not None:
        _check_unique(report, labels["tracksMeta"], tm, ("id",))
    if tr is not None and tm is not None:
        _check_tracks_meta(
            report, (L, labels["tracksMeta"]), tr, tm, tid="id", mid="id", frame="frame",
            sizes=(("width", "width"), ("height", "height")),
        )  # fmt: skip
        _highd_sentinels(report, labels, tr, tm)
    _check_unit(report, labels["tracksMeta"], "width", _num(tm, "width"), "m")
    fps = None
    if _one_row(report, labels["recordingMeta"], rm):
        fps = _scalar(rm, "frameRate")
        duration = _scalar(rm, "duration")
        last = round(duration * fps) if fps and duration is not None else None
        _check_frames_vs_recording(report, L, _num(tr, "frame"), last, "duration x frameRate")
        _check_frames_vs_recording(
            report, labels["tracksMeta"], _num(tm, "finalFrame"), last, "duration x frameRate", "finalFrame"
        )
        if tm is not None:
            classes = tm["class"] if "class" in tm else pd.Series(dtype=object)
            R = labels["recordingMeta"]
            _check_count(report, R, "numVehicles", _scalar(rm, "numVehicles"), len(tm), f"rows of {labels['tracksMeta']}")
            _check_count(report, R, "numCars", _scalar(rm, "numCars"), int((classes == "Car").sum()), "Car tracks")
            _check_count(report, R, "numTrucks", _scalar(rm, "numTrucks"), int((classes == "Truck").sum()), "Truck tracks")
    if tr is None:
        return
    if rm is not None and len(rm) == 1:
        _highd_lanes(report, labels, tr, rm)
    neighbours = {"preceding": "precedingId", "following": "followingId"} | {
        n[:-2]: n for n in _NEIGHBOURS[2:]
    }
    plausibility.check_neighbours(report, L, _neighbour_frame(tr, "id", "frame", neighbours), neighbours)
    if fps:
        w, h = _nan(tr, "width"), _nan(tr, "height")
        c = pd.DataFrame(
            {
                "row": np.arange(len(tr)),
                "trackId": _nan(tr, "id"),
                "frame": _nan(tr, "frame"),
                "time": _nan(tr, "frame") / fps,
                "x": _nan(tr, "x") + w / 2,
                "y": _nan(tr, "y") + h / 2,
                "length": w,
                "width": h,
            }
        )
        vx, vy = _nan(tr, "xVelocity"), _nan(tr, "yVelocity")
        if vx is not None and vy is not None:
            c["speed"] = np.hypot(vx, vy)
        ax, ay = _nan(tr, "xAcceleration"), _nan(tr, "yAcceleration")
        if ax is not None:
            c["ax"], c["ay"] = ax, ay if ay is not None else 0.0
        c = c[np.isfinite(c.trackId) & np.isfinite(c.time) & np.isfinite(c.x) & np.isfinite(c.y)]
        plausibility.check_motion(report, L, c, speed_column="xVelocity", acceleration_column="xAcceleration")
        plausibility.check_overlaps(report, L, c, "x")


#: Rows whose centre is this close to a marking (m) are not checked against their laneId.
LANE_MARGIN = 0.05


def _markings(report: Report, label: str, rm: pd.DataFrame, column: str) -> list[float] | None:
    """Marking y positions from a ``a;b;c`` cell; None when absent or empty, a failure when malformed."""
    if column not in rm:
        return None
    text = rm[column].iloc[0]
    if not isinstance(text, str) or not text.strip():
        return None
    try:
        values = [float(v) for v in text.split(";")]
    except ValueError:
        report.add(
            Failure(label, column, 0, "type", f"{column} = {text!r}; expected y positions separated by ';' (m)")
        )
        return None
    if any(b <= a for a, b in zip(values, values[1:], strict=False)):
        report.add(Failure(label, column, 0, "type", f"{column} = {text!r}; expected increasing y positions"))
        return None
    return values


def _highd_lanes(report: Report, labels: dict[str, str], tr: pd.DataFrame, rm: pd.DataFrame) -> None:
    """laneId against the lane markings: highD numbers the lanes between consecutive
    upper markings 2, 3, ... and those between lower markings on from there."""
    R, L = labels["recordingMeta"], labels["tracks"]
    upper = _markings(report, R, rm, "upperLaneMarkings")
    lower = _markings(report, R, rm, "lowerLaneMarkings")
    y, h, lane = _num(tr, "y"), _num(tr, "height"), _num(tr, "laneId")
    if upper is None or lower is None or y is None or h is None:
        return
    yc = y + h / 2
    expected = np.full(len(tr), np.nan)
    near = np.zeros(len(tr), dtype=bool)
    for marks, first_id in ((upper, 2), (lower, len(upper) + 2)):
        m = np.asarray(marks)
        k = np.searchsorted(m, yc, side="right")  # marks[k-1] <= yc < marks[k]
        inside = (k >= 1) & (k < len(m))
        expected = np.where(inside, first_id + k - 1, expected)
        near |= np.min(np.abs(yc[:, None] - m[None, :]), axis=1) < LANE_MARGIN
    ids = _num(tr, "id")
    off = np.isfinite(yc) & np.isnan(expected) & ~near
    first_off = pd.Series(np.flatnonzero(off), index=ids[off]).groupby(level=0).min().to_numpy() if off.any() else np.flatnonzero(off)
    report.add_rows(
        L, "y", "lane-coverage", first_off,
        lambda i: f"track {ids[first_off[i]]:g}: centre y = {yc[first_off[i]]:.2f} m (line {first_off[i] + 2}) "
        f"is outside every lane of {R} (upper {upper}, lower {lower})",
    )  # fmt: skip
    if lane is None:
        return
    bad = np.flatnonzero(np.isfinite(expected) & np.isfinite(lane) & (lane != expected) & ~near)
    report.add_rows(
        L, "laneId", "lane-mismatch", bad,
        lambda i: f"laneId = {lane[bad[i]]:g} (line {bad[i] + 2}) but the centre y = {yc[bad[i]]:.2f} m lies in "
        f"lane {expected[bad[i]]:g} of the markings",
    )  # fmt: skip


def _highd_sentinels(report: Report, labels: dict[str, str], tr: pd.DataFrame, tm: pd.DataFrame) -> None:
    """dhw without a preceding vehicle, and a -1 minimum for a track that has a preceding vehicle."""
    pre, dhw = _num(tr, "precedingId"), _num(tr, "dhw")
    L = labels["tracks"]
    if pre is not None and dhw is not None:
        rows = np.flatnonzero((pre == 0) & np.isfinite(dhw) & (dhw != 0))
        report.add_rows(
            L, "dhw", "sentinel", rows,
            lambda i: f"dhw = {dhw[rows[i]]:g} m (line {rows[i] + 2}) but precedingId = 0 (none); expected dhw 0",
        )  # fmt: skip
        ids = _num(tr, "id")
        with_pre = set(ids[(pre > 0) & (dhw > 0)].tolist()) if ids is not None else set()
        mid, min_dhw = _num(tm, "id"), _num(tm, "minDHW")
        if mid is not None and min_dhw is not None:
            rows2 = np.flatnonzero((min_dhw == -1) & np.isin(mid, list(with_pre)))
            report.add_rows(
                labels["tracksMeta"], "minDHW", "sentinel", rows2,
                lambda i: f"track {mid[rows2[i]]:g}: minDHW = -1 (none) but the track has rows with a preceding vehicle",
            )  # fmt: skip


# --------------------------------------------------------------------------- inD


def _validate_ind(report: Report, path: Path) -> None:
    folder, prefixes = _find_prefixes(path)
    if not prefixes:
        report.add(Failure("recording", None, None, "missing-table", f"{path}: no NN_tracks.csv files found"))
        return
    for prefix in prefixes:
        labels = {t: f"{prefix}_{t}.csv" for t in ("tracks", "tracksMeta", "recordingMeta")}
        tr = read_csv_checked(report, folder / labels["tracks"], labels["tracks"], IND["tracks"])
        tm = read_csv_checked(report, folder / labels["tracksMeta"], labels["tracksMeta"], IND["tracksMeta"])
        rm = read_csv_checked(report, folder / labels["recordingMeta"], labels["recordingMeta"], IND["recordingMeta"])
        L = labels["tracks"]
        if tr is not None:
            _check_unique(report, L, tr, ("trackId", "frame"))
        if tm is not None:
            _check_unique(report, labels["tracksMeta"], tm, ("trackId",))
        if tr is not None and tm is not None:
            _check_tracks_meta(
                report, (L, labels["tracksMeta"]), tr, tm, tid="trackId", mid="trackId", frame="frame",
                sizes=(("width", "width"), ("length", "length")), lifetime="trackLifetime",
            )  # fmt: skip
        if tm is not None and "class" in tm:
            vehicle = ~tm["class"].isin(["pedestrian", "bicycle"]).to_numpy()
            _check_unit(report, labels["tracksMeta"], "length", _nan(tm, "length")[vehicle], "m")
        fps = None
        if _one_row(report, labels["recordingMeta"], rm):
            fps = _scalar(rm, "frameRate")
            duration = _scalar(rm, "duration")
            last = round(duration * fps) - 1 if fps and duration is not None else None
            _check_frames_vs_recording(report, L, _num(tr, "frame"), last, "duration x frameRate - 1")
            if tm is not None:
                R = labels["recordingMeta"]
                vru = int(tm["class"].isin(["pedestrian", "bicycle"]).sum()) if "class" in tm else 0
                _check_count(report, R, "numTracks", _scalar(rm, "numTracks"), len(tm), f"rows of {labels['tracksMeta']}")
                _check_count(report, R, "numVRUs", _scalar(rm, "numVRUs"), vru, "pedestrian and bicycle tracks")
                _check_count(report, R, "numVehicles", _scalar(rm, "numVehicles"), len(tm) - vru, "other tracks")
        if tr is not None and fps:
            c = pd.DataFrame(
                {
                    "row": np.arange(len(tr)),
                    "trackId": _nan(tr, "trackId"),
                    "frame": _nan(tr, "frame"),
                    "time": _nan(tr, "frame") / fps,
                    "x": _nan(tr, "xCenter"),
                    "y": _nan(tr, "yCenter"),
                    "speed": np.hypot(_nan(tr, "xVelocity"), _nan(tr, "yVelocity")),
                    "ax": _nan(tr, "xAcceleration"),
                    "ay": _nan(tr, "yAcceleration"),
                    "length": _nan(tr, "length"),
                    "width": _nan(tr, "width"),
                    "heading": np.radians(_nan(tr, "heading")),
                }
            )
            c = c[np.isfinite(c.trackId) & np.isfinite(c.time) & np.isfinite(c.x) & np.isfinite(c.y)]
            plausibility.check_motion(report, L, c, speed_column="xVelocity", acceleration_column="xAcceleration")
            vehicles = c
            if tm is not None and "class" in tm:
                vru_ids = set(_nan(tm, "trackId")[tm["class"].isin(["pedestrian", "bicycle"]).to_numpy()].tolist())
                vehicles = c[~c.trackId.isin(vru_ids)]
            plausibility.check_overlaps(report, L, vehicles, "xCenter")


# --------------------------------------------------------------------------- NGSIM


def _validate_ngsim(report: Report, path: Path) -> None:
    files = [path] if path.is_file() else sorted(path.glob("*.csv")) or sorted(path.glob("*.txt")) if path.is_dir() else []
    if not files:
        report.add(Failure("recording", None, None, "missing-table", f"{path}: no NGSIM .csv file found"))
        return
    for f in files:
        _ngsim_file(report, f)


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
    first_line = df.attrs.get("first_line", 2)
    _check_unique(report, label, df, ("Vehicle_ID", "Frame_ID"))
    vid, fid = _num(df, "Vehicle_ID"), _num(df, "Frame_ID")
    if vid is None or fid is None:
        return
    total = _num(df, "Total_Frames")
    if total is not None:
        counts = pd.Series(vid).map(pd.Series(vid).value_counts()).to_numpy(float)
        bad = np.flatnonzero(np.isfinite(total) & np.isfinite(vid) & (total != counts))
        first = pd.Series(bad, index=vid[bad]).groupby(level=0).min().to_numpy() if bad.size else bad
        report.add_rows(
            label, "Total_Frames", "count-mismatch", first,
            lambda i: f"vehicle {vid[first[i]]:g}: Total_Frames = {total[first[i]]:g} but the file has "
            f"{counts[first[i]]:g} rows for it",
        )  # fmt: skip
    gt = _num(df, "Global_Time")
    if gt is not None:
        offset = gt - fid * 100.0
        ok = np.isfinite(offset)
        if ok.any():
            ref = float(np.median(offset[ok]))
            rows = np.flatnonzero(ok & (np.abs(offset - ref) > 1.0))
            report.add_rows(
                label, "Global_Time", "time-mismatch", rows,
                lambda i: f"Global_Time = {gt[rows[i]]:g} ms (line {rows[i] + first_line}) is off the 100 ms per Frame_ID "
                f"clock by {offset[rows[i]] - ref:g} ms",
            )  # fmt: skip
    length = _num(df, "v_length")
    if length is not None and vid is not None:
        per_vehicle = pd.Series(length).groupby(vid).median().to_numpy(float)
        _check_unit(report, label, "v_length", per_vehicle, "ft")
    if length is not None:
        per = pd.DataFrame({"v": vid, "L": length}).groupby("v")["L"]
        spread = (per.transform("max") - per.transform("min")).to_numpy(float)
        bad = np.flatnonzero(np.isfinite(spread) & (spread > 0.1))
        first = pd.Series(bad, index=vid[bad]).groupby(level=0).min().to_numpy() if bad.size else bad
        report.add_rows(
            label, "v_length", "size-mismatch", first,
            lambda i: f"vehicle {vid[first[i]]:g}: v_length varies by {spread[first[i]]:g} ft along its track",
        )  # fmt: skip
    pre, spacing = _num(df, "Preceding"), _num(df, "Space_Headway")
    if pre is not None and spacing is not None:
        rows = np.flatnonzero((pre == 0) & np.isfinite(spacing) & (spacing != 0))
        report.add_rows(
            label, "Space_Headway", "sentinel", rows,
            lambda i: f"Space_Headway = {spacing[rows[i]]:g} ft (line {rows[i] + first_line}) but Preceding = 0 (none)",
        )  # fmt: skip
    neighbours = {"preceding": "Preceding", "following": "Following"}
    plausibility.check_neighbours(report, label, _neighbour_frame(df, "Vehicle_ID", "Frame_ID", neighbours), neighbours)
    gx, gy = _num(df, "Global_X"), _num(df, "Global_Y")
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
        c["speed"] = _nan(df, "v_Vel") * FEET
    if "v_Acc" in df:
        c["ax"], c["ay"] = _nan(df, "v_Acc") * FEET, 0.0
    c = c[np.isfinite(c.trackId) & np.isfinite(c.frame) & np.isfinite(c.x) & np.isfinite(c.y)]
    plausibility.check_motion(report, label, c, speed_column="v_Vel", acceleration_column="v_Acc")


# --------------------------------------------------------------------------- dtdata


def _newer_versions(report: Report, folder: Path, prefix: str) -> bool:
    from dtdata.formats._common import newer_schema_versions

    found = newer_schema_versions(folder)
    for name, table, version in found:
        label = f"{prefix}/{name}" if prefix else name
        report.add(
            Failure(
                label, None, None, "schema-version",
                f"{folder / name}: {table} schema version {version} is newer than {schema_version(table)}, "
                "the version this dtdata reads; upgrade dtdata to validate it",
            )
        )  # fmt: skip
    return bool(found)


def _read_dtdata_csv(report: Report, path: Path, table: str, label: str) -> pd.DataFrame | None:
    """One table of a dtdata CSV export, typed by the schema; bad cells stay text for the validator."""
    if not path.is_file():
        report.add(Failure(label, None, None, "missing-table", f"{path} not found"))
        return None
    try:
        raw = pd.read_csv(path, dtype=str, keep_default_na=False)
    except (ValueError, OSError, UnicodeDecodeError) as exc:
        report.add(Failure(label, None, None, "unreadable", f"{path} cannot be read as CSV: {exc}"))
        return None
    kinds = {c.name: c.kind for c in columns(table)}
    out = {}
    for name in raw.columns:
        text = raw[name]
        if isinstance(text, pd.DataFrame):
            text = text.iloc[:, 0]
        empty = text.str.strip() == ""
        kind = kinds.get(name, "string")
        if kind in ("integer", "number"):
            num = pd.to_numeric(text.where(~empty, None), errors="coerce")
            bad = num.isna() & ~empty
            out[name] = num if not bad.any() else text.where(bad, num).where(~empty, None).astype(object)
        elif kind == "boolean":
            flag = text.str.strip().str.lower().map({"true": True, "false": False})
            bad = flag.isna() & ~empty
            out[name] = flag.where(~bad, text).where(~empty, None).astype(object)
        else:
            out[name] = text.where(~empty, None).astype(object)
    return pd.DataFrame(out)


def _dtdata_recording(report: Report, folder: Path, prefix: str, max_rows: int) -> None:
    if _newer_versions(report, folder, prefix):
        return
    if (folder / "tracks.parquet").is_file() or not (folder / "tracks.csv").is_file():
        report.extend(validate_path(folder, max_rows=max_rows), prefix=prefix)
        try:
            tracks = pq.read_table(folder / "tracks.parquet").to_pandas()
            meta = pq.read_table(folder / "tracksMeta.parquet").to_pandas()
            rec = pq.read_table(folder / "recordingMeta.parquet").to_pandas()
        except Exception:  # noqa: BLE001 - unreadable tables were reported by validate_path
            return
    else:
        sub = Report(max_rows)
        frames = {t: _read_dtdata_csv(sub, folder / f"{t}.csv", t, f"{t}.csv") for t in TABLES}
        sub.extend(validate_tables(frames, max_rows=max_rows))
        report.extend(sub, prefix=prefix)
        if any(frames[t] is None for t in TABLES):
            return
        tracks, meta, rec = (frames[t] for t in TABLES)
        for df in (tracks, meta):
            for col in df.columns:
                if df[col].dtype == object and col != "class":
                    df[col] = pd.to_numeric(df[col], errors="coerce")
    label = f"{prefix}/tracks" if prefix else "tracks"
    need = {"trackId", "frame", "time", "xCenter", "yCenter"}
    if not need <= set(tracks.columns):
        return
    neighbours = {"preceding": "precedingId", "following": "followingId"} | {
        n[:-2]: n for n in _NEIGHBOURS[2:]
    }
    present = {k: v for k, v in neighbours.items() if v in tracks}
    nb = pd.DataFrame(
        {"row": np.arange(len(tracks)), "trackId": _nan(tracks, "trackId"), "frame": _nan(tracks, "frame")}
    )
    for kind, col in present.items():
        nb[kind] = _nan(tracks, col)
    nb = nb[np.isfinite(nb.trackId) & np.isfinite(nb.frame)].astype({"trackId": np.int64, "frame": np.int64})
    plausibility.check_neighbours(report, label, nb, present)
    size = meta.set_index("trackId")[["length", "width"]] if {"trackId", "length", "width"} <= set(meta) else None
    c = pd.DataFrame(
        {
            "row": np.arange(len(tracks)),
            "trackId": _nan(tracks, "trackId"),
            "frame": _nan(tracks, "frame"),
            "time": _nan(tracks, "time"),
            "x": _nan(tracks, "xCenter"),
            "y": _nan(tracks, "yCenter"),
            "speed": _nan(tracks, "speed"),
            "ax": _nan(tracks, "xAcceleration"),
            "ay": _nan(tracks, "yAcceleration"),
            "heading": np.radians(_nan(tracks, "heading")),
        }
    )
    if size is not None and not size.index.duplicated().any():
        c["length"] = pd.Series(c["trackId"]).map(size["length"]).to_numpy(float)
        c["width"] = pd.Series(c["trackId"]).map(size["width"]).to_numpy(float)
    c = c[np.isfinite(c.trackId) & np.isfinite(c.time) & np.isfinite(c.x) & np.isfinite(c.y)]
    if len(rec) != 1:
        return
    plausibility.check_motion(report, label, c, speed_column="speed", acceleration_column="xAcceleration")
    plausibility.check_overlaps(report, label, c, "xCenter")


def _validate_dtdata(report: Report, path: Path, max_rows: int) -> None:
    def is_rec(p: Path) -> bool:
        return any((p / f"{t}.parquet").is_file() or (p / f"{t}.csv").is_file() for t in TABLES)

    if path.is_dir() and is_rec(path):
        _dtdata_recording(report, path, "", max_rows)
        return
    subs = sorted(p for p in path.iterdir() if p.is_dir() and is_rec(p)) if path.is_dir() else []
    if not subs:
        report.extend(validate_path(path, max_rows=max_rows))
        return
    for sub in subs:
        _dtdata_recording(report, sub, sub.name, max_rows)


# --------------------------------------------------------------------------- entry point


def validate_drop(path: str | Path, fmt: str = "dtdata", *, max_rows: int = MAX_ROWS) -> Report:
    """Validate a data drop in one of :data:`FORMATS`.

    Args:
        path: dtdata: a build, recording folder or table file. highd/ind: the
            folder with ``NN_tracks.csv`` ... (or a folder above it). ngsim: a
            CSV file or a folder of them.
        fmt: ``dtdata``, ``highd``, ``ind`` or ``ngsim``.
        max_rows: Failing rows listed per (file, column, rule); the rest are counted.

    Returns:
        A :class:`~dtdata.validation.engine.Report`; ``report.ok`` is False when any
        error (not warning) was found.

    Raises:
        ValueError: ``fmt`` is not one of :data:`FORMATS`.

    Example:
        >>> validate_drop("/nonexistent", "highd").by_rule()
        {'missing-table': 1}
    """
    if fmt not in FORMATS:
        raise ValueError(f"unknown format {fmt!r}; expected one of: {', '.join(FORMATS)}")
    path = Path(path)
    report = Report(max_rows)
    if fmt == "dtdata":
        _validate_dtdata(report, path, max_rows)
    elif fmt == "highd":
        _validate_highd(report, path)
    elif fmt == "ind":
        _validate_ind(report, path)
    else:
        _validate_ngsim(report, path)
    return report
