"""Read built recordings and datasets back into pandas.

Example:
    >>> import dtdata
    >>> t = dtdata.load("build/demo/demo01")  # doctest: +SKIP
    >>> t.tracks.groupby("trackId").speed.mean().head()  # doctest: +SKIP
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pandas as pd
import pyarrow.parquet as pq

from dtdata.errors import InputError

__all__ = ["Tables", "load", "recording_folders"]

_NAMES = ("tracks", "tracksMeta", "recordingMeta")


@dataclass(frozen=True)
class Tables:
    """The three tables of a recording, or of a dataset concatenated.

    For a dataset folder each table gains a ``recordingId`` column first
    (tracks and tracksMeta; recordingMeta has it already).
    """

    tracks: pd.DataFrame
    tracksMeta: pd.DataFrame  # noqa: N815 - highD table name
    recordingMeta: pd.DataFrame  # noqa: N815 - highD table name

    def __iter__(self):
        return iter((self.tracks, self.tracksMeta, self.recordingMeta))


def recording_folders(path: Path) -> list[Path]:
    """The recording folders under a dataset folder (those holding tracks.parquet)."""
    return sorted(p for p in path.iterdir() if p.is_dir() and (p / "tracks.parquet").is_file())


def _read(folder: Path, name: str) -> pd.DataFrame:
    f = folder / f"{name}.parquet"
    if not f.is_file():
        raise InputError(f"{f}: table not found; expected a dtdata recording folder")
    try:
        return pq.read_table(f).to_pandas()
    except Exception as exc:  # pyarrow raises several types for bad files
        raise InputError(f"{f}: cannot read Parquet table: {exc}") from None


def load(path: str | Path) -> Tables:
    """Load a recording folder, or every recording of a dataset folder.

    Args:
        path: ``BUILD/<recording>`` or ``BUILD``.

    Returns:
        :class:`Tables` with ``tracks``, ``tracksMeta`` and ``recordingMeta``.
        Nullable columns hold ``NaN``/``None`` (or pandas ``<NA>``) where
        the Parquet value is null.

    Raises:
        InputError: The folder holds no recording, or a table is unreadable.

    Example:
        >>> tracks, meta, rec = load("build/demo/demo01")  # doctest: +SKIP
    """
    path = Path(path)
    if not path.is_dir():
        raise InputError(f"{path}: not a folder; expected a recording or dataset folder")
    if (path / "tracks.parquet").is_file() or (path / "tracksMeta.parquet").is_file():
        return Tables(*(_read(path, n) for n in _NAMES))
    folders = recording_folders(path)
    if not folders:
        raise InputError(f"{path}: no recordings found (expected tracks.parquet in it or in its subfolders)")
    parts: dict[str, list[pd.DataFrame]] = {n: [] for n in _NAMES}
    for folder in folders:
        for n in _NAMES:
            df = _read(folder, n)
            if "recordingId" not in df.columns:
                df.insert(0, "recordingId", folder.name)
            parts[n].append(df)
    return Tables(*(pd.concat(parts[n], ignore_index=True) for n in _NAMES))
