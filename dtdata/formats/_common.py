"""Pieces shared by the exporters: recordings in, staged folders out.

An exporter turns the recordings of a build (:class:`Recording`) into the
files of one external format and reads such files back into dtdata tables.
Every exporter subclasses :class:`Exporter`; :func:`export_build` stages all
files in a hidden folder next to the destination and moves the finished
folder into place, so a failed export never leaves a half-written one.

Example:
    >>> recs = read_build("build/demo")  # doctest: +SKIP
    >>> export_build("build/demo", "highd", "exports/highd")  # doctest: +SKIP
"""

from __future__ import annotations

import contextlib
import json
import shutil
import uuid
from abc import ABC, abstractmethod
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import pandas as pd
import pyarrow.parquet as pq

from dtdata import __version__
from dtdata.building.output import check_parents, clean_stale, swap_into_place, writer_lock
from dtdata.errors import InputError, OutputError, UsageError
from dtdata.io import recording_folders
from dtdata.validation.engine import validate_path
from dtdata.validation.schema import TABLES, columns, parse_version, schema_version

__all__ = [
    "Recording",
    "Exporter",
    "read_build",
    "export_build",
    "staged_folder",
    "EXPORT_MARKER",
    "parse_version",
    "FEET",
    "num_stationary",
]

#: Marker file in an export folder: format, source build and recording ids.
EXPORT_MARKER = "export.json"
#: Metres per foot (international foot).
FEET = 0.3048


@dataclass
class Recording:
    """One recording's three tables, as dtdata writes them (0-based frames, SI units).

    Attributes:
        recording_id: dtdata recording id (the folder name in a build).
        tracks, tracksMeta, recordingMeta: The tables; nulls are NaN/None.
        manifest: The recording's ``manifest.json`` (None when absent).
        folder: The folder it was read from (None when made in memory).
    """

    recording_id: str
    tracks: pd.DataFrame
    tracksMeta: pd.DataFrame  # noqa: N815 - highD table name
    recordingMeta: pd.DataFrame  # noqa: N815 - highD table name
    manifest: dict[str, Any] | None = field(default=None, repr=False)
    folder: Path | None = None

    @property
    def frame_rate(self) -> float:
        """Frames per second of the recording (recordingMeta.frameRate)."""
        return float(self.recordingMeta["frameRate"].iloc[0])


def newer_schema_versions(folder: Path) -> list[tuple[str, str, str]]:
    """Tables of a recording folder written with a newer schema than this dtdata's.

    Looks at each Parquet file's ``dtdata.schema_version`` metadata and at
    ``manifest.json``'s ``schemaVersions``.

    Returns:
        ``(file name, table, version found)`` for each newer one.
    """
    found: list[tuple[str, str, str]] = []
    for table in TABLES:
        path = folder / f"{table}.parquet"
        if not path.is_file():
            continue
        try:
            meta = pq.read_schema(path).metadata or {}
        except Exception:  # noqa: BLE001 - unreadable files are reported elsewhere
            continue
        version = meta.get(b"dtdata.schema_version")
        if version and parse_version(version.decode()) > parse_version(schema_version(table)):
            found.append((path.name, table, version.decode()))
    manifest = folder / "manifest.json"
    if manifest.is_file():
        try:
            versions = json.loads(manifest.read_text(encoding="utf-8")).get("schemaVersions") or {}
        except (OSError, ValueError, AttributeError):
            versions = {}
        for table, version in versions.items() if isinstance(versions, dict) else ():
            if table in TABLES and parse_version(version) > parse_version(schema_version(table)):
                found.append((manifest.name, table, str(version)))
    return found


def _read_parquet(path: Path) -> pd.DataFrame:
    if not path.is_file():
        raise InputError(f"{path}: table not found; expected a dtdata recording folder")
    try:
        return pq.read_table(path).to_pandas()
    except Exception as exc:  # noqa: BLE001 - pyarrow raises several types
        raise InputError(f"{path}: cannot read Parquet table: {exc}") from None


def read_build(path: str | Path) -> list[Recording]:
    """Read every recording of a build folder (or one recording folder).

    Raises:
        InputError: No recording found, a table is missing or unreadable, or a
            table was written by a newer schema version than this dtdata reads.
    """
    path = Path(path)
    if not path.is_dir():
        raise InputError(f"{path}: not a folder; expected a dtdata build or recording folder")
    folders = [path] if (path / "tracks.parquet").is_file() else recording_folders(path)
    if not folders:
        raise InputError(f"{path}: no recordings found (expected tracks.parquet in it or its subfolders)")
    out = []
    for folder in folders:
        newer = newer_schema_versions(folder)
        if newer:
            name, table, version = newer[0]
            raise InputError(
                f"{folder / name}: {table} schema version {version} is newer than the "
                f"{schema_version(table)} this dtdata {__version__} reads; upgrade dtdata"
            )
        tables = [_read_parquet(folder / f"{t}.parquet") for t in TABLES]
        manifest = None
        if (folder / "manifest.json").is_file():
            try:
                manifest = json.loads((folder / "manifest.json").read_text(encoding="utf-8"))
            except ValueError as exc:
                raise InputError(f"{folder / 'manifest.json'}: not valid JSON: {exc}") from None
        rec_id = str(tables[2]["recordingId"].iloc[0]) if len(tables[2]) else folder.name
        out.append(Recording(rec_id, *tables, manifest=manifest, folder=folder))
    return out


def num_stationary(rec: Recording) -> int | None:
    """How many of the recording's vehicles are stationary, for the export's ``export.json``.

    recordingMeta.numStationaryVehicles, else the tracksMeta.stationary
    flags; None for a build written before schema 1.1.0 (no such columns).
    """
    r = rec.recordingMeta
    if "numStationaryVehicles" in r and len(r) and pd.notna(r["numStationaryVehicles"].iloc[0]):
        return int(r["numStationaryVehicles"].iloc[0])
    if "stationary" in rec.tracksMeta:
        return int(rec.tracksMeta["stationary"].eq(True).sum())
    return None


def _video_path(rec: Recording) -> Path | None:
    """The recording's source video from its manifest, tried as given and next to the build."""
    video = ((rec.manifest or {}).get("inputs") or {}).get("video") or {}
    text = video.get("path") if isinstance(video, dict) else None
    if not isinstance(text, str):
        return None
    given = Path(text)
    tries = [given]
    if not given.is_absolute() and rec.folder is not None:
        # The path is relative to where the build ran: try the folders above the build.
        tries += [base / given for base in rec.folder.resolve().parents]
    return next((p for p in tries if p.is_file()), None)


def reference_image(rec: Recording) -> np.ndarray | None:
    """A picture of the site: ``reference.png`` in the recording folder, else the video's first frame.

    The first frame of the recording is decoded from the source video named
    in ``manifest.json`` (``videoStart`` into the file). Returns a BGR image,
    or None when neither is available.
    """
    import cv2

    if rec.folder is not None and (rec.folder / "reference.png").is_file():
        img = cv2.imread(str(rec.folder / "reference.png"), cv2.IMREAD_COLOR)
        if img is not None:
            return img
    video = _video_path(rec)
    if video is None:
        return None
    from dtdata.video.decode import iter_frames

    r = rec.recordingMeta.iloc[0]
    start = int(round(float(r.get("videoStart") or 0.0) * float(r["frameRate"])))
    try:
        for _, frame in iter_frames(video, start, start + 1):
            return frame
    except InputError:
        return None
    return None


def empty_tracks(n: int) -> dict[str, Any]:
    """Columns of a dtdata tracks table of ``n`` rows, all missing (NaN/None)."""
    return {c.name: np.full(n, np.nan) for c in columns("tracks")}


def ordered(table: str, data: dict[str, Any], n: int) -> pd.DataFrame:
    """A DataFrame with every column of ``table`` in schema order; absent ones NaN/None."""
    out = {}
    for c in columns(table):
        if c.name in data:
            out[c.name] = data[c.name]
        elif c.kind == "string":
            out[c.name] = pd.Series([None] * n, dtype=object)
        else:
            out[c.name] = np.full(n, np.nan)
    return pd.DataFrame(out)


def nullable_ids(values: Any) -> np.ndarray:
    """Neighbour/lane ids as float (NaN = none) from a nullable integer column."""
    return pd.to_numeric(pd.Series(values), errors="coerce").to_numpy(dtype=float)


def wrap_heading(degrees: Any) -> np.ndarray:
    """Angles in degrees wrapped to dtdata's heading range (-180, 180].

    Example:
        >>> wrap_heading([-180.0, 190.0]).tolist()
        [180.0, -170.0]
    """
    return 180.0 - np.mod(180.0 - np.asarray(degrees, dtype=float), 360.0)


def sentinel(values: Any, fill: float) -> np.ndarray:
    """``values`` as floats with every missing value replaced by ``fill``."""
    arr = nullable_ids(values)
    return np.where(np.isnan(arr), fill, arr)


def unsentinel(values: Any, none: float) -> np.ndarray:
    """``values`` as floats with the sentinel ``none`` turned into NaN."""
    arr = pd.to_numeric(pd.Series(values), errors="coerce").to_numpy(dtype=float)
    return np.where(arr == none, np.nan, arr)


def write_csv(df: pd.DataFrame, path: Path, float_format: str | None = None) -> None:
    """Write a CSV with ``\\n`` line ends and empty cells for missing values."""
    df.to_csv(path, index=False, float_format=float_format, lineterminator="\n", na_rep="")


@contextlib.contextmanager
def staged_folder(dest: Path, fmt: str, source: str) -> Iterator[Path]:
    """Stage an export folder; move it to ``dest`` when the block succeeds.

    ``dest`` must be absent, empty, or an earlier dtdata export (it holds
    :data:`EXPORT_MARKER`), which is then replaced as a whole; the marker
    lists the files the export wrote, and an earlier export that holds
    other files (a user's notes) is refused, naming them, so that nothing
    of the user's is deleted.

    Raises:
        UsageError: ``dest`` is a file, is below a file, or holds files dtdata did not write.
        OutputError: The folder cannot be written or moved into place.
    """
    dest = Path(dest)
    if dest.exists() and not dest.is_dir():
        raise UsageError(f"{dest}: destination is a file; expected a folder for the export")
    check_parents(dest, "export")
    if dest.is_dir() and any(dest.iterdir()):
        if not (dest / EXPORT_MARKER).is_file():
            entries = sorted(e.name for e in dest.iterdir())
            shown = ", ".join(entries[:3]) + (", ..." if len(entries) > 3 else "")
            raise UsageError(
                f"{dest}: destination holds files that dtdata did not export ({shown}); "
                "expected an empty folder or an earlier dtdata export (choose another --dest)"
            )
        foreign = _foreign_files(dest)
        if foreign:
            shown = ", ".join(foreign[:3]) + (", ..." if len(foreign) > 3 else "")
            raise UsageError(
                f"{dest}: the earlier export there also holds files dtdata did not write ({shown}); "
                "the export replaces the folder as a whole: move them out or choose another --dest"
            )
    tag = uuid.uuid4().hex[:8]
    parent = dest.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
        clean_stale(parent, prefix=f".{dest.name}.")
        staging = parent / f".{dest.name}.staging-{tag}"
    except OSError as exc:
        raise OutputError(f"{dest}: cannot create the export folder: {exc.strerror}") from None
    with writer_lock(parent, tag):
        try:
            staging.mkdir()
        except OSError as exc:
            raise OutputError(f"{dest}: cannot create the export folder: {exc.strerror}") from None
        yield from _fill_and_swap(staging, dest, parent, tag, fmt, source)


def _foreign_files(dest: Path) -> list[str]:
    """Files of an earlier export folder that the export did not write (its marker lists those it wrote).

    A marker of an older dtdata without the list: files changed after the marker was written.
    """
    marker = dest / EXPORT_MARKER
    try:
        listed = json.loads(marker.read_text(encoding="utf-8")).get("files")
    except (OSError, ValueError, AttributeError):
        listed = None
    found = sorted(str(p.relative_to(dest)) for p in dest.rglob("*") if p.is_file() and p != marker)
    if isinstance(listed, list):
        return [f for f in found if f not in set(listed)]
    written = marker.stat().st_mtime
    return [f for f in found if (dest / f).stat().st_mtime > written + 2.0]


def _fill_and_swap(staging: Path, dest: Path, parent: Path, tag: str, fmt: str, source: str) -> Iterator[Path]:
    try:
        yield staging
        marker = {
            "format": fmt,
            "source": source,
            "dtdataVersion": __version__,
            "created": datetime.now(UTC).isoformat(timespec="seconds"),
        }
        marker_path = staging / EXPORT_MARKER
        if marker_path.is_file():
            marker |= json.loads(marker_path.read_text(encoding="utf-8"))
        marker["files"] = sorted(str(p.relative_to(staging)) for p in staging.rglob("*") if p.is_file() and p != marker_path)
        marker_path.write_text(json.dumps(marker, indent=2) + "\n", encoding="utf-8")
        swap_into_place(staging, dest, parent / f".{dest.name}.old-{tag}", "export")
    finally:
        if staging.exists():
            shutil.rmtree(staging, ignore_errors=True)


class Exporter(ABC):
    """An external format: writes recordings to files and reads them back.

    Subclasses set :attr:`name` and implement :meth:`write` and :meth:`read`.
    """

    name: ClassVar[str]
    #: What the format keeps and loses, in one line (shown by ``dtdata export --help``).
    summary: ClassVar[str] = ""

    @abstractmethod
    def write(self, recordings: Sequence[Recording], folder: Path) -> list[Path]:
        """Write the recordings' files into ``folder`` (an empty staging folder).

        Returns:
            The files written.
        """

    @abstractmethod
    def read(self, folder: str | Path) -> list[Recording]:
        """Read an export folder back into dtdata tables (0-based frames, SI units).

        Columns the format does not carry are NaN/None.

        Raises:
            InputError: A file is missing or unreadable.
        """


def export_build(build: str | Path, fmt: str, dest: str | Path) -> list[Path]:
    """Export every recording of a build folder to ``dest`` in format ``fmt``.

    Args:
        build: A build folder or one recording folder.
        fmt: An exporter name (``dtdata.registry.available("exporter")``).
        dest: The destination folder, replaced as a whole when complete.

    Returns:
        The files written, at their final place.

    Raises:
        InputError: The build cannot be read, is from a newer schema, or
            breaks its schema (the first failures are in the message).
        UsageError: ``dest`` holds files dtdata did not export.

    Example:
        >>> export_build("build/demo", "ngsim", "exports/ngsim")  # doctest: +SKIP
    """
    from dtdata.registry import resolve

    exporter: Exporter = resolve("exporter", fmt)()
    recordings = read_build(build)
    report = validate_path(build)
    if not report.ok:
        raise InputError(
            f"{build}: the build breaks its schema, so it is not exported "
            f"(run dtdata validate {build}):\n{report.to_text(limit=5)}"
        )
    dest = Path(dest)
    with staged_folder(dest, fmt, str(build)) as staging:
        written = exporter.write(recordings, staging)
        names = [p.relative_to(staging) for p in written]
    return [dest / n for n in names]


def read_export(folder: str | Path) -> dict[str, Any]:
    """The export marker of a folder, or an empty dict when there is none."""
    path = Path(folder) / EXPORT_MARKER
    if not path.is_file():
        return {}
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except ValueError as exc:
        raise InputError(f"{path}: not valid JSON: {exc}") from None
    return data if isinstance(data, dict) else {}
