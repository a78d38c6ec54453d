"""Stage runner: the manifest of a recording (provenance: versions, hashes, settings, calibration, registration, timings)."""

from __future__ import annotations

import hashlib
import json
import logging
import platform
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pandas as pd

from dtdata import __version__
from dtdata.building.executor import file_sha256
from dtdata.geometry.calibrate import (
    Calibration,
)
from dtdata.recipe import Flight, Recipe
from dtdata.stages.tables import median_or_none
from dtdata.types import FrameTransform
from dtdata.validation import schema
from dtdata.video.decode import (
    VideoInfo,
)

log = logging.getLogger(__name__)


def flight_manifest(
    recipe: Recipe,
    flight: Flight,
    video: Path,
    truth: Path | None,
    info: VideoInfo,
    cal: Calibration,
    transforms: list[FrameTransform],
    timings: dict[str, float],
    cache_dir: Path | None = None,
) -> dict[str, Any]:
    import av
    import filterpy
    import pyarrow

    settings = flight.settings.to_dict()
    degraded = [t.frame for t in transforms if not t.ok]
    errors = [t.error_px for t in transforms if t.ok and t.inliers > 0]
    return {
        "dtdataVersion": __version__,
        "created": datetime.now(UTC).isoformat(timespec="seconds"),
        "recordingId": flight.id,
        "dataset": recipe.name,
        "recipe": {"path": str(recipe.path) if recipe.path else None, "sha256": recipe.sha256},
        "settings": settings,
        "settingsSha256": hashlib.sha256(json.dumps(settings, sort_keys=True).encode()).hexdigest(),
        "synthetic": flight.synthetic.to_dict() if flight.synthetic else None,
        "inputs": {
            "video": {"path": str(video.resolve()), "sha256": file_sha256(video, cache_dir), "bytes": video.stat().st_size},
            "truth": None if truth is None else {"path": str(truth.resolve()), "sha256": file_sha256(truth, cache_dir)},
        },
        "detector": _detector_record(flight, cache_dir),
        "video": {"width": info.width, "height": info.height, "fps": info.fps, "frames": info.num_frames},
        "schemaVersions": {t: schema.schema_version(t) for t in schema.TABLES + schema.EXTRA_TABLES},
        "calibration": {
            "georeference": None if flight.georeference is None else flight.georeference.report,
            "numGcps": int(len(cal.pixels)),
            "rmseM": cal.rmse_m,
            "residualsM": [round(float(r), 6) for r in cal.residuals_m],
            "homography": cal.H.tolist(),
            "gcps": [
                {"pixel": [float(u), float(v)], "world": [float(x), float(y)], "residualM": round(float(r), 6)}
                for (u, v), (x, y), r in zip(cal.pixels, cal.world, cal.residuals_m, strict=True)
            ],
        },
        "registration": {
            "frames": len(transforms),
            "degradedFrames": degraded[:1000],
            "numDegraded": len(degraded),
            "medianErrorPx": float(np.median(errors)) if errors else None,
            "medianCoverage": median_or_none([t.coverage for t in transforms if t.ok]),
            "keyframes": sorted({t.anchor for t in transforms if t.ok and t.anchor != flight.reference_frame and t.anchor >= 0}),
        },
        "timings": timings,
        "environment": {
            "python": platform.python_version(),
            "platform": platform.platform(),
            "numpy": np.__version__,
            "pandas": pd.__version__,
            "pyarrow": pyarrow.__version__,
            "opencv": cv2.__version__,
            "av": av.__version__,
            "filterpy": getattr(filterpy, "__version__", "unknown"),
        },
    }


def _detector_record(flight: Flight, cache_dir: Path | None) -> dict[str, Any]:
    """Which detector found the vehicles, and the model file it read (path and SHA-256)."""
    from dtdata.stages.detection import model_file

    d = flight.settings.detector
    model = model_file(d)
    out: dict[str, Any] = {"name": d.name, "model": None}
    if model is not None and model.is_file():
        out["model"] = {"path": str(model.resolve()), "sha256": file_sha256(model, cache_dir), "bytes": model.stat().st_size}
    return out
