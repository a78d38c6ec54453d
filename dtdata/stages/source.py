"""Stage runner: the flight's source video, rendering a synthetic flight first where the recipe asks for one."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import shutil
from pathlib import Path

from dtdata.building.output import BuildFolder, write_json_atomic
from dtdata.recipe import Flight
from dtdata.resources import synth_version
from dtdata.stages.common import Progress

__all__ = ["resolve_video"]


def resolve_video(flight: Flight, folder: BuildFolder, progress: Progress) -> tuple[Flight, Path, Path | None]:
    """The flight's video and truth file; a synthetic flight is rendered (once) into the build cache.

    A synthetic flight without GCPs in the recipe takes those of its render.
    The render is keyed by its spec and the renderer's version and source, so
    a render of another version is not reused; a render interrupted or
    failed leaves nothing behind.
    """
    if flight.synthetic is None:
        assert flight.video is not None
        return flight, flight.video, flight.truth
    from dtdata.synth import render_flight

    spec = flight.synthetic
    # A render of another dtdata version or renderer is not reused.
    made_by = {"spec": spec.to_dict(), "renderer": synth_version()}
    key = hashlib.sha256(json.dumps(made_by, sort_keys=True).encode()).hexdigest()[:12]
    cache = folder.cache / "synth" / f"{flight.id}-{key}"
    done = cache / "done.json"
    if not done.is_file():
        tmp = cache.with_name(cache.name + ".tmp")
        # Renders of this flight left by an interrupted run (of this spec or an earlier one).
        for stale in cache.parent.glob(f"{flight.id}-" + "[0-9a-f]" * 12 + ".tmp"):
            shutil.rmtree(stale, ignore_errors=True)
        tmp.parent.mkdir(parents=True, exist_ok=True)
        try:
            res = render_flight(
                spec, tmp, progress=lambda d, t: progress(flight.id, "synthesize", d, t), flight_id=flight.id
            )
            gcps = [{"pixel": list(p), "world": list(w)} for p, w in res.gcps]
            write_json_atomic(tmp / "done.json", {"gcps": gcps})
            shutil.rmtree(cache, ignore_errors=True)
            tmp.rename(cache)
        finally:
            # Interrupted (Ctrl-C) or failed: no half-made render stays behind.
            shutil.rmtree(tmp, ignore_errors=True)
    gcp_data = json.loads(done.read_text())["gcps"]
    if not flight.gcps:
        from dtdata.recipe import GCP

        gcps = tuple(GCP(pixel=tuple(g["pixel"]), world=tuple(g["world"])) for g in gcp_data)
        flight = dataclasses.replace(flight, gcps=gcps)
    truth = flight.truth or cache / "truth.parquet"
    return flight, cache / "video.mp4", truth
