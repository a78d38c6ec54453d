"""Cache of intermediate stage results under a build folder, stored as data, never as code.

One file per recording and stage, ``.cache/stages/<recording>/<stage>.npz``:
a NumPy archive of plain arrays, read with ``allow_pickle=False``, so a
build folder copied from someone else can never run code when it is read.
The archive holds the key it was made with (``__key__``), which is read
and compared before any of the data is: a result is reused only when the
key matches, i.e. when everything the stage depends on (dtdata's version,
the video's content hash, the settings) is unchanged. Any other file
(another key, another format, unreadable, or a ``.pkl`` left by an older
dtdata, which is never opened) is ignored and replaced.

A stage result is stored by its shape (``__layout__``, JSON): a tuple or
list of :class:`~dtdata.types.FrameTransform` lists, :class:`~dtdata.types.TrackedBoxes`,
NumPy arrays of numbers, and plain numbers, strings, booleans and None.
Files are written to a temporary name and renamed, so an interrupted build
never leaves a half-written entry.

The results of a recording are also bound to the content of the files its
recipe names (:func:`bind_inputs`): when a detections, tracks or model file
changes, that recording's stage results are dropped, whatever the stage key
holds.

Example:
    >>> store(Path("/tmp/b/.cache"), "f1", "tracking", "k1", (transforms, tracked))  # doctest: +SKIP
    >>> load(Path("/tmp/b/.cache"), "f1", "tracking", "k1")  # doctest: +SKIP
    ([FrameTransform(frame=0, ...), ...], TrackedBoxes(...))
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import uuid
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from dtdata.types import FrameTransform, TrackedBoxes

__all__ = ["load", "store", "path_of", "bind_inputs"]

log = logging.getLogger(__name__)

_FORMAT = 2
_INPUTS = "inputs.json"


def path_of(cache: Path, recording: str, stage: str) -> Path:
    """Where a stage's result of a recording is kept."""
    return cache / "stages" / recording / f"{stage}.npz"


class _Unsupported(TypeError):
    pass


def _encode(value: Any, arrays: dict[str, np.ndarray]) -> Any:
    """The layout of ``value`` (JSON), its arrays added to ``arrays``."""

    def put(a: np.ndarray) -> str:
        a = np.asarray(a)
        if a.dtype == object or a.dtype.hasobject:
            raise _Unsupported("arrays of Python objects cannot be stored as data")
        name = f"a{len(arrays)}"
        arrays[name] = a
        return name

    if value is None or isinstance(value, bool | int | float | str):
        return {"v": value}
    if isinstance(value, np.ndarray):
        return {"array": put(value)}
    if isinstance(value, TrackedBoxes):
        return {
            "tracked": {
                k: put(getattr(value, k)) for k in ("frame", "track_id", "boxes_ref", "boxes_frame", "scores")
            }
        }
    if isinstance(value, list | tuple) and value and all(isinstance(v, FrameTransform) for v in value):
        return {
            "transforms": {
                "frame": put(np.array([t.frame for t in value], np.int64)),
                "H": put(np.stack([t.H for t in value])),
                "inliers": put(np.array([t.inliers for t in value], np.int64)),
                "error_px": put(np.array([t.error_px for t in value], np.float64)),
                "ok": put(np.array([t.ok for t in value], bool)),
                "coverage": put(np.array([t.coverage for t in value], np.float64)),
                "anchor": put(np.array([t.anchor for t in value], np.int64)),
            },
            "tuple": isinstance(value, tuple),
        }
    if isinstance(value, list | tuple):
        return {"items": [_encode(v, arrays) for v in value], "tuple": isinstance(value, tuple)}
    raise _Unsupported(f"a {type(value).__name__} cannot be stored as data")


def _decode(layout: Any, data: Any) -> Any:
    if "v" in layout:
        return layout["v"]
    if "array" in layout:
        return data[layout["array"]]
    if "tracked" in layout:
        return TrackedBoxes(**{k: data[n] for k, n in layout["tracked"].items()})
    if "transforms" in layout:
        a = {k: data[n] for k, n in layout["transforms"].items()}
        out = [
            FrameTransform(
                frame=int(a["frame"][i]),
                H=a["H"][i],
                inliers=int(a["inliers"][i]),
                error_px=float(a["error_px"][i]),
                ok=bool(a["ok"][i]),
                coverage=float(a["coverage"][i]),
                anchor=int(a["anchor"][i]),
            )
            for i in range(len(a["frame"]))
        ]
        return tuple(out) if layout.get("tuple") else out
    items = [_decode(v, data) for v in layout["items"]]
    return tuple(items) if layout.get("tuple") else items


def load(cache: Path, recording: str, stage: str, key: str) -> Any | None:
    """The cached result, or None when absent, stale or unreadable.

    The key is compared before any result array is read; nothing in the
    file is unpickled.
    """
    path = path_of(cache, recording, stage)
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as data:
            if "__key__" not in data.files or "__format__" not in data.files:
                return None
            if int(data["__format__"]) != _FORMAT or str(data["__key__"]) != key:
                return None
            layout = json.loads(str(data["__layout__"]))
            return _decode(layout, data)
    except (OSError, ValueError, KeyError, TypeError, IndexError, zipfile.BadZipFile, EOFError) as exc:
        log.info("%s: unreadable stage cache, ignored (%s)", path, exc)
        return None


def store(cache: Path, recording: str, stage: str, key: str, value: Any) -> None:
    """Keep a stage's result; a failure to write (or a result that is not plain data) only costs a re-run later."""
    path = path_of(cache, recording, stage)
    arrays: dict[str, np.ndarray] = {}
    try:
        layout = _encode(value, arrays)
    except _Unsupported as exc:
        log.warning("%s: %s stage not cached (%s)", recording, stage, exc)
        return
    tmp = path.with_name(f".{path.stem}.{uuid.uuid4().hex[:8]}.tmp.npz")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez(
            tmp,
            __format__=np.array(_FORMAT),
            __key__=np.array(key),
            __layout__=np.array(json.dumps(layout)),
            **arrays,
        )
        os.replace(tmp, path)
        # An entry of an older dtdata (a pickle) is never read: remove it.
        path.with_suffix(".pkl").unlink(missing_ok=True)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        log.warning("%s: %s stage not cached (%s); a rebuild computes it again", path, stage, exc)


def bind_inputs(cache: Path, recording: str, digest: dict[str, Any]) -> bool:
    """Tie a recording's cached stage results to the content of its input files.

    ``digest`` describes the files the stages read (name and SHA-256 by
    recipe field, :func:`dtdata.building.executor.files_digest`). Where it
    differs from the one the results were made with, every cached stage
    result of the recording is removed.

    Returns:
        True when earlier results were dropped.
    """
    folder = cache / "stages" / recording
    marker = folder / _INPUTS
    try:
        known = json.loads(marker.read_text())
    except (OSError, ValueError):
        known = None
    if known == digest:
        return False
    dropped = known is not None and folder.is_dir() and any(p.name != _INPUTS for p in folder.iterdir())
    if dropped:
        log.info("%s: an input file changed; cached stage results dropped", recording)
    try:
        if folder.is_dir():
            shutil.rmtree(folder)
        folder.mkdir(parents=True, exist_ok=True)
        tmp = marker.with_name(f".{_INPUTS}.{uuid.uuid4().hex[:8]}.tmp")
        tmp.write_text(json.dumps(digest, sort_keys=True))
        os.replace(tmp, marker)
    except OSError as exc:
        log.warning("%s: stage cache not bound to its inputs (%s)", folder, exc)
    return dropped
