"""Detections of a recording kept in HDF5, so rebuilding does not detect again.

One file per recording (``<cache>/detections/<recording id>.h5``) holds one
group per key. The key is a hash of the video's content (SHA-256 of its
bytes), the detector and stabilisation settings, the frame range and the
region of interest, so any change that alters the detections misses the
cache. Groups are written to a temporary file that replaces the old one,
so a crash never leaves a half-written cache. The file holds only numeric
and byte-string arrays and is read without pickle, so a build folder copied
from someone else runs no code when its cache is read.

Example:
    >>> cache = DetectionCache(Path("build/.cache"), "f1")  # doctest: +SKIP
    >>> dets = cache.load(key)  # None on a miss  # doctest: +SKIP
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from dtdata.types import Detections

__all__ = ["DetectionCache", "video_hash", "cache_key"]

log = logging.getLogger(__name__)


def video_hash(path: str | Path) -> str:
    """SHA-256 of a file's bytes (see :func:`dtdata.building.executor.file_sha256`)."""
    from dtdata.building.executor import file_sha256

    return file_sha256(Path(path))


def cache_key(video_sha256: str, settings: dict[str, Any]) -> str:
    """The cache key of a video and the settings that shape its detections.

    dtdata's version and a digest of its source are part of the key
    (:func:`dtdata.resources.code_version`): a cache folder left by another
    version or another checkout (whose detector may differ) is never read,
    only replaced.
    """
    from dtdata.resources import code_version

    blob = json.dumps({"dtdata": code_version(), "video": video_sha256, "settings": settings}, sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:32]


class DetectionCache:
    """The HDF5 detection cache of one recording.

    Args:
        folder: The cache folder (``OUTPUT/.cache``).
        recording_id: The flight id.
    """

    def __init__(self, folder: Path, recording_id: str) -> None:
        self.path = Path(folder) / "detections" / f"{recording_id}.h5"

    def load(self, key: str) -> list[Detections] | None:
        """The cached detections for ``key``, or None on a miss (or an unreadable file)."""
        import h5py

        if not self.path.is_file():
            return None
        try:
            with h5py.File(self.path, "r") as f:
                if key not in f:
                    return None
                g = f[key]
                frames = g["frame"][()]
                boxes, scores = g["boxes"][()], g["scores"][()]
                labels = np.array([s.decode() for s in g["labels"][()]], dtype=object)
                oriented = g["oriented"][()]
                # Caches written before blob ids were kept hold other detections: a miss.
                blob = g["blob"][()]
                has_blob = bool(g.attrs["has_blob"])
                space = str(g.attrs["space"])
                index = g["index"][()]
        except (OSError, KeyError):
            return None
        out = []
        for k, i in enumerate(index):
            sel = frames == i
            o = oriented[sel]
            out.append(
                Detections(
                    frame=int(i),
                    boxes=boxes[sel],
                    scores=scores[sel],
                    space=space,
                    oriented=None if np.isnan(o).all() or not len(o) else o,
                    labels=labels[sel],
                    blob=blob[sel] if has_blob and sel.any() else None,
                )
            )
            del k
        return out

    def store(self, key: str, dets: Sequence[Detections], settings: dict[str, Any]) -> None:
        """Write the detections of every frame under ``key`` (other keys are kept)."""
        import h5py

        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.path.with_suffix(".h5.tmp")
        tmp.unlink(missing_ok=True)
        if self.path.is_file():
            try:
                with h5py.File(self.path, "r") as src, h5py.File(tmp, "w") as dst:
                    for name in src:
                        if name != key:
                            src.copy(src[name], dst, name=name)
            except OSError:
                tmp.unlink(missing_ok=True)
        n = [len(d) for d in dets]
        frames = np.repeat([d.frame for d in dets], n).astype(np.int64)
        cat = lambda xs, shape: np.concatenate(xs) if xs else np.zeros(shape)  # noqa: E731
        boxes = cat([d.boxes for d in dets], (0, 4))
        scores = cat([d.scores for d in dets], (0,))
        oriented = cat(
            [d.oriented if d.oriented is not None else np.full((len(d), 5), np.nan) for d in dets], (0, 5)
        )
        blob = cat([d.blob if d.blob is not None else np.full(len(d), -1, np.int64) for d in dets], (0,))
        labels = [
            str(x).encode() for d in dets for x in (d.labels if d.labels is not None else ["unknown"] * len(d))
        ]
        # A cache that cannot be written (a full disk) costs only a re-run later.
        try:
            with h5py.File(tmp, "a") as f:
                g = f.create_group(key)
                g.create_dataset("index", data=np.array([d.frame for d in dets], np.int64))
                g.create_dataset("frame", data=frames)
                g.create_dataset("boxes", data=boxes.reshape(-1, 4), compression="gzip")
                g.create_dataset("scores", data=scores)
                g.create_dataset("oriented", data=oriented.reshape(-1, 5), compression="gzip")
                g.create_dataset("labels", data=np.array(labels, dtype="S"))
                g.create_dataset("blob", data=blob.astype(np.int64))
                g.attrs["has_blob"] = any(d.blob is not None for d in dets)
                g.attrs["space"] = dets[0].space if dets else "reference"
                g.attrs["settings"] = json.dumps(settings, sort_keys=True, default=str)
            os.replace(tmp, self.path)
        except OSError as exc:
            tmp.unlink(missing_ok=True)
            log.warning("%s: detections not cached (%s); a rebuild detects them again", self.path, exc)
