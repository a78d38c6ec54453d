"""Plugins by name: detectors, trackers and exporters, imported only when used.

Each kind maps a name (as written in a recipe or on the command line) to a
``"module:attribute"`` string; the module is imported on first use, so
optional dependencies (onnxruntime, torch) load only for the plugins that
need them.

Example:
    >>> from dtdata.registry import resolve
    >>> resolve("tracker", "sort").__name__
    'SortTracker'
"""

from __future__ import annotations

import importlib
from typing import Any

from dtdata.errors import RecipeError

__all__ = ["PLUGINS", "resolve", "available"]

#: kind -> name -> "module:attribute".
PLUGINS: dict[str, dict[str, str]] = {
    "detector": {
        "motion": "dtdata.detect.motion:MotionDetector",
        "learned": "dtdata.detect.learned:LearnedDetector",
        "onnx": "dtdata.detect.onnx:OnnxDetector",
        "file": "dtdata.detect.precomputed:FileDetector",
    },
    "tracker": {
        "sort": "dtdata.track.sort:SortTracker",
        "bytetrack": "dtdata.track.bytetrack:ByteTracker",
        "deepsort": "dtdata.track.deepsort:DeepSortTracker",
        "ocsort": "dtdata.track.ocsort:OcSortTracker",
    },
    "exporter": {
        "highd": "dtdata.formats.highd:HighdExporter",
        "ind": "dtdata.formats.ind:IndExporter",
        "ngsim": "dtdata.formats.ngsim:NgsimExporter",
        "mot": "dtdata.formats.mot:MotExporter",
        "csv": "dtdata.formats.plain_csv:CsvExporter",
    },
}


def available(kind: str) -> list[str]:
    """Names registered for a kind, sorted."""
    if kind not in PLUGINS:
        raise KeyError(f"unknown plugin kind {kind!r}; expected one of: {', '.join(PLUGINS)}")
    return sorted(PLUGINS[kind])


def resolve(kind: str, name: str) -> Any:
    """Import and return the plugin registered as ``name`` for ``kind``.

    Raises:
        RecipeError: No such plugin ("unknown tracker 'x'; available: ...").
    """
    table = PLUGINS.get(kind)
    if table is None:
        raise KeyError(f"unknown plugin kind {kind!r}; expected one of: {', '.join(PLUGINS)}")
    target = table.get(name)
    if target is None:
        raise RecipeError(f"unknown {kind} {name!r}; available: {', '.join(available(kind))}")
    module, attr = target.split(":")
    return getattr(importlib.import_module(module), attr)
