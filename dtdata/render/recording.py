"""Everything the pictures need about one built recording, read leniently.

:func:`open_recording` gathers the tables, the manifest, the per-frame
registration, the calibration and the GCPs of a recording folder. A part
that is absent or unreadable does not stop it: it is left as ``None`` and
a sentence saying what is missing is added to :attr:`Recording.missing`,
so the report can show what it has and mark the rest. Callers that cannot
work without a part (the video renderer needs the tracks table and the
video) ask for it with :meth:`Recording.require`.

Example:
    >>> rec = open_recording("build/demo/demo01")  # doctest: +SKIP
    >>> rec.tracks.speed.mean(), rec.missing  # doctest: +SKIP
    (21.3, [])
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow.parquet as pq

from dtdata.errors import InputError

__all__ = ["Recording", "open_recording", "dataset_recordings", "registration_homographies", "REGISTRATION_FILE"]

log = logging.getLogger(__name__)

#: Per-frame registration written beside the tables by the build (schemas/frames.schema.json).
REGISTRATION_FILE = "frames.parquet"

_TABLES = ("tracks", "tracksMeta", "recordingMeta")


@dataclass
class Recording:
    """One recording folder, with whatever parts of it could be read.

    Attributes:
        folder: The recording folder.
        recording_id: The folder's name, which the build makes the recording id;
            it names the recording's pictures, so it is unique within a build.
        tracks, tracksMeta, recordingMeta: The tables, ``None`` when absent.
        manifest: ``manifest.json`` as a dict, ``None`` when absent.
        registration: Per-frame registration (``frame``, ``h11``..``h33``,
            ``inliers``, ``errorPx``, ``ok``), ``None`` when absent.
        missing: One sentence per part that is absent or unreadable.
    """

    folder: Path
    recording_id: str
    tracks: pd.DataFrame | None = None
    tracksMeta: pd.DataFrame | None = None  # noqa: N815 - highD table name
    recordingMeta: pd.DataFrame | None = None  # noqa: N815 - highD table name
    manifest: dict[str, Any] | None = None
    registration: pd.DataFrame | None = None
    missing: list[str] = field(default_factory=list)

    def require(self, *parts: str) -> None:
        """Raise :class:`InputError` unless every named part was read.

        Raises:
            InputError: Naming the first absent part and its file.
        """
        files = {"manifest": "manifest.json", "registration": REGISTRATION_FILE}
        for p in parts:
            if getattr(self, p) is None:
                name = files.get(p, f"{p}.parquet")
                raise InputError(f"{self.folder / name}: not found or unreadable; expected a dtdata recording folder")

    @property
    def fps(self) -> float | None:
        """Frame rate in Hz, from recordingMeta or the manifest."""
        if self.recordingMeta is not None and len(self.recordingMeta):
            return float(self.recordingMeta["frameRate"].iloc[0])
        v = (self.manifest or {}).get("video") or {}
        return float(v["fps"]) if v.get("fps") else None

    @property
    def num_frames(self) -> int | None:
        """Frames in the recording, from recordingMeta or the manifest."""
        if self.recordingMeta is not None and len(self.recordingMeta):
            return int(self.recordingMeta["numFrames"].iloc[0])
        r = (self.manifest or {}).get("registration") or {}
        return int(r["frames"]) if r.get("frames") is not None else None

    @property
    def video_start_frame(self) -> int:
        """Index in the source video of the recording's frame 0."""
        if self.recordingMeta is None or not len(self.recordingMeta) or self.fps is None:
            return 0
        return int(round(float(self.recordingMeta["videoStart"].iloc[0]) * self.fps))

    @property
    def video_path(self) -> Path | None:
        """The source video that the manifest names (it may have moved since)."""
        p = (((self.manifest or {}).get("inputs") or {}).get("video") or {}).get("path")
        return Path(p) if p else None

    @property
    def truth_path(self) -> Path | None:
        """The ground-truth table that the manifest names, if any."""
        p = (((self.manifest or {}).get("inputs") or {}).get("truth") or {}).get("path")
        return Path(p) if p else None

    @property
    def calibration(self) -> dict[str, Any]:
        """The manifest's calibration block (homography, residuals, GCPs); empty if absent."""
        return dict((self.manifest or {}).get("calibration") or {})

    @property
    def ground_to_reference(self) -> np.ndarray | None:
        """3x3 homography from ground metres to reference pixels, if recorded."""
        H = self.calibration.get("homography")
        return None if H is None else np.linalg.inv(np.asarray(H, dtype=np.float64))

    @property
    def gcps(self) -> list[dict[str, Any]]:
        """GCPs as ``{"pixel": [u, v], "world": [x, y], "residualM": r}`` (reference pixels)."""
        return list(self.calibration.get("gcps") or [])


def _homographies(reg: pd.DataFrame) -> np.ndarray:
    cols = [f"h{k // 3 + 1}{k % 3 + 1}" for k in range(9)]
    return reg[cols].to_numpy(dtype=np.float64).reshape(-1, 3, 3)


def registration_homographies(rec: Recording, num_frames: int) -> np.ndarray:
    """(num_frames, 3, 3) frame -> reference homographies; identity where not recorded."""
    out = np.repeat(np.eye(3)[None], num_frames, axis=0)
    reg = rec.registration
    if reg is not None and len(reg):
        frames = reg["frame"].to_numpy()
        ok = (frames >= 0) & (frames < num_frames)
        out[frames[ok]] = _homographies(reg)[ok]
    return out


def _read_parquet(rec: Recording, name: str, file: str) -> pd.DataFrame | None:
    path = rec.folder / file
    if not path.is_file():
        rec.missing.append(f"{name}: {path} not found")
        return None
    try:
        return pq.read_table(path).to_pandas()
    except Exception as exc:  # pyarrow raises several types for bad files
        rec.missing.append(f"{name}: {path} cannot be read as Parquet ({exc})")
        return None


def open_recording(folder: str | Path) -> Recording:
    """Read what there is of a recording folder; never fails on a missing part.

    Args:
        folder: ``BUILD/<recording>``.

    Returns:
        A :class:`Recording`; absent parts are ``None`` and listed in
        ``missing``.

    Raises:
        InputError: ``folder`` is not a folder.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(f"{folder}: not a folder; expected a recording folder of a build")
    rec = Recording(folder=folder, recording_id=folder.name)
    for name in _TABLES:
        setattr(rec, name, _read_parquet(rec, name, f"{name}.parquet"))
    mpath = folder / "manifest.json"
    if mpath.is_file():
        try:
            rec.manifest = json.loads(mpath.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            rec.missing.append(f"manifest: {mpath} cannot be read as JSON ({exc})")
    else:
        rec.missing.append(f"manifest: {mpath} not found")
    rec.registration = _read_parquet(rec, "registration", REGISTRATION_FILE)
    if rec.registration is not None and "registrationDegraded" in rec.registration:
        rec.registration["ok"] = ~rec.registration["registrationDegraded"].astype(bool)
    video = rec.video_path
    if video is not None and not video.is_file():
        rec.missing.append(f"video: {video} (named in manifest.json) not found; it may have moved")
    return rec


def dataset_recordings(build: str | Path) -> list[Recording]:
    """Every recording folder of a build (folders with any table or a manifest), read leniently.

    Raises:
        InputError: ``build`` is not a folder or holds no recording.
    """
    build = Path(build)
    if not build.is_dir():
        raise InputError(f"{build}: not a folder; expected a build folder (the output of dtdata build)")
    subs = sorted(
        p
        for p in build.iterdir()
        if p.is_dir()
        and not p.name.startswith(".")
        and (any((p / f"{t}.parquet").is_file() for t in _TABLES) or (p / "manifest.json").is_file())
    )
    if not subs:
        raise InputError(
            f"{build}: holds no recording (expected subfolders with tracks.parquet or manifest.json)"
        )
    return [open_recording(p) for p in subs]
