"""Cross-table checks shared by every layout: dtdata's tables and highD, inD and NGSIM drops.

Each check reads plain numeric columns, whatever the table came from: a
pandas DataFrame read from CSV, or the Arrow columns of a dtdata table after
:func:`dtdata.validation.tables.check_table`. A check finds the failing rows
and adds them to a :class:`~dtdata.validation.report.Report`; the wording
of the message stays with the layout (a dtdata table speaks of rows, a CSV
file of lines), so that each layout reads as its users expect.

Example:
    >>> import pandas as pd
    >>> rows, first = duplicate_rows(pd.DataFrame({"id": [1, 2, 1], "frame": [0, 0, 0]}))
    >>> rows.tolist(), first.tolist()
    ([2], [0])
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Protocol

import numpy as np
import pandas as pd
import pyarrow as pa

from dtdata.validation.report import Failure, Report

__all__ = [
    "NEIGHBOUR_COLUMNS",
    "LENGTH_RANGE",
    "Wording",
    "numbers",
    "numbers_or_nan",
    "scalar",
    "duplicate_rows",
    "first_row_per_track",
    "per_track",
    "check_tracks_vs_meta",
    "check_frames_within",
    "check_count",
    "check_one_row",
    "check_unit",
    "neighbour_frame",
]

#: A table as the checks read it: a DataFrame, or column name -> Arrow array.
Table = pd.DataFrame | Mapping[str, pa.Array | pa.ChunkedArray]

#: Canonical neighbour kind (as :func:`dtdata.dataset.plausibility.check_neighbours`
#: names it) -> the highD/dtdata column.
NEIGHBOUR_COLUMNS: dict[str, str] = {
    "preceding": "precedingId",
    "following": "followingId",
    "leftPreceding": "leftPrecedingId",
    "leftAlongside": "leftAlongsideId",
    "leftFollowing": "leftFollowingId",
    "rightPreceding": "rightPrecedingId",
    "rightAlongside": "rightAlongsideId",
    "rightFollowing": "rightFollowingId",
}

#: Plausible median vehicle length per unit, for the ``unit`` check: (low, high).
LENGTH_RANGE = {"m": (2.5, 20.0), "ft": (8.0, 65.0)}


# --------------------------------------------------------------------------- reading columns


def numbers(table: Table | None, name: str) -> np.ndarray | None:
    """A column as float64 (anything that is not a number: NaN), or None when absent.

    Args:
        table: A DataFrame or column name -> Arrow array (None: no table).
        name: The column.

    Example:
        >>> numbers(pd.DataFrame({"a": ["1", "x"]}), "a").tolist()
        [1.0, nan]
    """
    if table is None or name not in table:
        return None
    col = table[name]
    if isinstance(col, pa.Array | pa.ChunkedArray):
        return col.cast(pa.float64(), safe=False).to_numpy(zero_copy_only=False)
    return pd.to_numeric(col, errors="coerce").to_numpy(dtype=float)


def numbers_or_nan(table: Table | None, name: str) -> np.ndarray:
    """A column as floats, all NaN when absent (for checks that skip missing values).

    Example:
        >>> numbers_or_nan(pd.DataFrame({"a": [1]}), "b").tolist()
        [nan]
    """
    values = numbers(table, name)
    if values is not None:
        return values
    if table is None:
        return np.full(0, np.nan)
    size = len(table) if isinstance(table, pd.DataFrame) else len(next(iter(table.values()), []))
    return np.full(size, np.nan)


def scalar(table: Table | None, name: str) -> float | None:
    """The one finite value of a one-row table's column, or None.

    Example:
        >>> scalar(pd.DataFrame({"frameRate": [25]}), "frameRate")
        25.0
    """
    values = numbers(table, name)
    if values is None or values.size != 1 or not np.isfinite(values[0]):
        return None
    return float(values[0])


# --------------------------------------------------------------------------- keys and tracks


def duplicate_rows(frame: pd.DataFrame, *, skip_missing: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Rows whose key (all columns of ``frame``) appeared on an earlier row.

    Args:
        frame: The key columns.
        skip_missing: Leave out rows with a missing key value (CSV drops);
            otherwise missing values compare equal (dtdata, where a null key
            is also reported as ``null``).

    Returns:
        (the repeated rows, for each the first row with the same key).
    """
    dup = frame.duplicated(keep="first").to_numpy()
    if skip_missing:
        dup = dup & frame.notna().all(axis=1).to_numpy()
    rows = np.flatnonzero(dup)
    if rows.size == 0:
        return rows, rows
    codes = frame.groupby(list(frame.columns), sort=False, dropna=False).ngroup().to_numpy()
    _, first = np.unique(codes, return_index=True)
    return rows, first[codes[rows]]


def first_row_per_track(rows: np.ndarray, ids: np.ndarray) -> np.ndarray:
    """Of failing ``rows``, the first of each track (``ids`` per row of the table), by track id.

    Example:
        >>> first_row_per_track(np.array([1, 2, 4]), np.array([7, 5, 5, 5, 7])).tolist()
        [1, 4]
    """
    rows = np.asarray(rows, dtype=np.int64)
    if rows.size == 0:
        return rows
    return pd.Series(rows, index=ids[rows]).groupby(level=0).min().to_numpy()


def per_track(
    ids: np.ndarray, frames: np.ndarray | None = None, detected: np.ndarray | None = None
) -> pd.DataFrame:
    """Per track id (sorted; rows without an id left out): what its rows say about it.

    Columns: ``n`` (rows), ``first`` (first row), and with ``frames``
    ``fmin``/``fmax``, with ``detected`` (booleans per row) ``det`` (their sum).

    Example:
        >>> per_track(np.array([2.0, 1, 2]), np.array([5.0, 0, 6]))[["n", "fmax"]].to_dict("list")
        {'n': [1, 2], 'fmax': [0.0, 6.0]}
    """
    valid = np.isfinite(ids)
    rows = pd.DataFrame({"id": ids[valid], "row": np.flatnonzero(valid)})
    aggs: dict[str, tuple[str, str]] = {"n": ("row", "size"), "first": ("row", "min")}
    if frames is not None:
        rows["frame"] = frames[valid]
        aggs |= {"fmin": ("frame", "min"), "fmax": ("frame", "max")}
    if detected is not None:
        rows["det"] = detected[valid]
        aggs["det"] = ("det", "sum")
    return rows.groupby("id", sort=True).agg(**aggs)


class Wording(Protocol):
    """How a layout words the failures of :func:`check_tracks_vs_meta`."""

    def unknown(self, track: float, rows: int, first: int) -> str:
        """A track with ``rows`` rows in tracks, first at row ``first``, that tracksMeta lacks."""
        ...

    def missing(self, track: float) -> str:
        """A tracksMeta track without rows in tracks."""
        ...

    def mismatch(self, track: float, column: str, stated: float, found: float) -> str:
        """tracksMeta's ``column`` states ``stated``; the track's rows give ``found``."""
        ...


#: tracksMeta column, per_track statistic, reason code.
_META_STATS = (
    ("numFrames", "n", "count-mismatch"),
    ("initialFrame", "fmin", "frame-range"),
    ("finalFrame", "fmax", "frame-range"),
    ("numDetections", "det", "count-mismatch"),
)


def check_tracks_vs_meta(
    report: Report,
    labels: tuple[str, str],
    id_columns: tuple[str, str],
    stats: pd.DataFrame,
    meta: Table,
    say: Wording,
) -> None:
    """Track ids known to both tables; numFrames, initialFrame, finalFrame, numDetections against the rows.

    Adds ``unknown-track`` (one per track, at its first row in tracks),
    ``missing-track``, and ``count-mismatch`` or ``frame-range`` where a
    tracksMeta column disagrees with the statistic of :func:`per_track`
    (a statistic that ``stats`` lacks is not checked).

    Args:
        report: Where the failures go.
        labels: (tracks, tracksMeta) as the report names them.
        id_columns: The track id column of each.
        stats: :func:`per_track` of the tracks table.
        meta: The tracksMeta table.
        say: The layout's wording.
    """
    t_label, m_label = labels
    meta_ids = numbers(meta, id_columns[1])
    if meta_ids is None:
        return
    ids = stats.index.to_numpy()
    known = meta_ids[np.isfinite(meta_ids)]
    unknown = stats[~np.isin(ids, known)]
    u_id, u_n, u_first = unknown.index.to_numpy(), unknown["n"].to_numpy(), unknown["first"].to_numpy()
    report.add_rows(
        t_label, id_columns[0], "unknown-track", u_first, lambda i: say.unknown(u_id[i], u_n[i], u_first[i])
    )
    missing = np.flatnonzero(np.isfinite(meta_ids) & ~np.isin(meta_ids, ids))
    report.add_rows(m_label, id_columns[1], "missing-track", missing, lambda i: say.missing(meta_ids[missing[i]]))
    matched = np.flatnonzero(np.isfinite(meta_ids) & np.isin(meta_ids, ids))
    found = stats.reindex(meta_ids[matched])
    for column, stat, rule in _META_STATS:
        have = numbers(meta, column)
        if have is None or stat not in found:
            continue
        want = found[stat].to_numpy(dtype=float)
        h = have[matched]
        off = np.flatnonzero(~np.isnan(h) & ~np.isnan(want) & (h != want))
        bad, hv, wv = matched[off], h[off], want[off]
        report.add_rows(
            m_label,
            column,
            rule,
            bad,
            lambda i, column=column, bad=bad, hv=hv, wv=wv: say.mismatch(meta_ids[bad[i]], column, hv[i], wv[i]),
        )


# --------------------------------------------------------------------------- the recording


def check_frames_within(
    report: Report,
    label: str,
    column: str,
    frames: np.ndarray | None,
    last: float | None,
    message: Callable[[int], str],
) -> None:
    """``frame-range`` for every row whose frame lies past ``last``.

    Args:
        report: Where the failures go.
        label: The table as the report names it.
        column: The column reported (``frame``, ``finalFrame``).
        frames: Its values (None: not checked).
        last: The last frame of the recording (None or not finite: not checked).
        message: The message for a failing row, given its index.

    Example:
        >>> r = Report(); check_frames_within(r, "tracks", "frame", np.array([0.0, 9]), 4, str)
        >>> r.rows("tracks", "frame", "frame-range").tolist()
        [1]
    """
    if frames is None or last is None or not np.isfinite(last):
        return
    rows = np.flatnonzero(np.isfinite(frames) & (frames > last))
    report.add_rows(label, column, "frame-range", rows, lambda i: message(int(rows[i])))


def check_count(
    report: Report, label: str, column: str, stated: float | None, actual: int, message: str
) -> None:
    """``count-mismatch`` at row 0 when a stated count is known and differs from ``actual``.

    Args:
        report: Where the failure goes.
        label: The recordingMeta table as the report names it.
        column: The column that states the count.
        stated: Its value (None: unknown, not checked).
        actual: The count found.
        message: What is wrong.

    Example:
        >>> r = Report(); check_count(r, "recordingMeta", "numTracks", 3.0, 4, "3 but 4"); r.by_rule()
        {'count-mismatch': 1}
    """
    if stated is not None and stated != actual:
        report.add(Failure(label, column, 0, "count-mismatch", message))


def check_one_row(report: Report, label: str, rows: int | None) -> bool:
    """Whether a recordingMeta table has exactly one row; ``count-mismatch`` if not.

    Args:
        report: Where the failure goes.
        label: The table as the report names it.
        rows: Its number of rows; None when it could not be read (no failure).

    Example:
        >>> r = Report(); check_one_row(r, "recordingMeta", 2), r.failures[0].message
        (False, 'recordingMeta has 2 rows; expected exactly 1')
    """
    if rows is None:
        return False
    if rows != 1:
        report.add(Failure(label, None, None, "count-mismatch", f"{label} has {rows} rows; expected exactly 1"))
        return False
    return True


def check_unit(report: Report, label: str, column: str, values: np.ndarray | None, unit: str) -> None:
    """``unit`` warning when the median vehicle length does not fit ``unit`` (m or ft).

    Args:
        report: Where the warning goes.
        label: The table as the report names it.
        column: The length column.
        values: Its values, one per vehicle or row (None: not checked).
        unit: ``m`` or ``ft`` (:data:`LENGTH_RANGE`).

    Example:
        >>> r = Report(); check_unit(r, "01_tracksMeta.csv", "width", np.array([15.0, 14.8]), "m")
        >>> r.by_rule()
        {}
    """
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


def neighbour_frame(
    tracks: Table, tid: str, frame: str, columns: Mapping[str, str], *, zero_is_none: bool
) -> pd.DataFrame:
    """The canonical frame of :func:`dtdata.dataset.plausibility.check_neighbours`.

    Args:
        tracks: The tracks table.
        tid: Its track id column.
        frame: Its frame column.
        columns: Canonical neighbour kind -> the table's column (absent ones skipped).
        zero_is_none: Ids of 0 or below mean "none" (highD, NGSIM); otherwise
            only a missing value does (dtdata).

    Returns:
        ``row``, ``trackId``, ``frame`` (integers, rows without them left
        out) and one float column per neighbour kind, NaN for none.
    """
    n = len(tracks) if isinstance(tracks, pd.DataFrame) else len(numbers_or_nan(tracks, tid))
    c = pd.DataFrame({"row": np.arange(n), "trackId": numbers_or_nan(tracks, tid), "frame": numbers_or_nan(tracks, frame)})
    for kind, col in columns.items():
        v = numbers(tracks, col)
        if v is not None:
            c[kind] = np.where(v > 0, v, np.nan) if zero_is_none else v
    return c[np.isfinite(c.trackId) & np.isfinite(c.frame)].astype({"trackId": np.int64, "frame": np.int64})
