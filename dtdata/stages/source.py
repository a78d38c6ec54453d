"""Stage runner: the flight's source video, rendering a synthetic flight first where the recipe asks for one."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import shutil
from pathlib import Path

import numpy as np

from dtdata.building.output import BuildFolder, write_json_atomic
from dtdata.errors import InputError
from dtdata.recipe import Flight
from dtdata.resources import synth_version
from dtdata.stages.common import Progress

__all__ = ["resolve_video", "georeferenced"]

log = logging.getLogger(__name__)
_MATCHES: dict[tuple, tuple] = {}


def resolve_video(flight: Flight, folder: BuildFolder, progress: Progress) -> tuple[Flight, Path, Path | None]:
    """The flight's video and truth file; a synthetic flight is rendered (once) into the build cache.

    A synthetic flight without GCPs in the recipe takes those of its render.
    The render is keyed by its spec and the renderer's version and source, so
    a render of another version is not reused; a render interrupted or
    failed leaves nothing behind.
    """
    if flight.synthetic is None:
        assert flight.video is not None
        return georeferenced(flight, flight.video), flight.video, flight.truth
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


def georeferenced(flight: Flight, video: Path) -> Flight:
    """The flight with GCPs from its orthophoto (``georeference:``), where it gives no ``gcps``.

    The reference frame is matched to the orthophoto
    (:func:`dtdata.geometry.orthophoto.match_orthophoto`; features inside
    the region of interest where there is one), and the match's figures go
    into ``flight.georeference.report`` for the calibration report and the
    manifest. GCPs in the recipe win over the orthophoto (a warning says so).
    A match is made once per process for the same video, orthophoto and settings.

    Raises:
        InputError: The orthophoto cannot be read, has no georeference, is in
            longitude/latitude of another datum than WGS84, or does not match the frame well enough.
    """
    g = flight.georeference
    if g is None:
        return flight
    if flight.gcps:
        if g.report is None:
            log.warning("%s: has both gcps and georeference; the gcps are used and the orthophoto is not", flight.field_path)
            flight = dataclasses.replace(flight, georeference=dataclasses.replace(g, report={"used": False}))
        return flight
    from dtdata.geometry.orthophoto import match_orthophoto, read_orthophoto
    from dtdata.recipe import GCP
    from dtdata.stages.frames import reference_image
    from dtdata.video.decode import probe

    files = tuple((p, p.stat().st_size, p.stat().st_mtime_ns) for p in (Path(video), Path(g.orthophoto)) if p.exists())
    key = (files, flight.reference_frame, flight.roi, g.min_inliers)
    if key not in _MATCHES:
        try:
            ortho = read_orthophoto(g.orthophoto)
        except InputError as exc:
            raise InputError(f"{exc} ({flight.field_path}.georeference)") from None
        if ortho.geographic and ortho.epsg not in (None, 4326, 4258, 4269):
            raise InputError(
                f"{g.orthophoto}: the orthophoto is in longitude/latitude of EPSG:{ortho.epsg}; expected WGS84 "
                f"(EPSG:4326) or a projected map frame in metres for {flight.field_path}.georeference (reproject it)"
            )
        ref = reference_image(flight, video)
        mask = None
        if flight.roi is not None:
            from dtdata.stages.frames import region_mask

            mask = region_mask(flight, probe(video))
        try:
            match = match_orthophoto(ref, ortho, mask=mask, min_inliers=g.min_inliers)
        except InputError as exc:
            raise InputError(f"{exc} ({flight.field_path}.georeference)") from None
        report = {"used": True, "orthophoto": str(Path(g.orthophoto).resolve()), "epsg": ortho.epsg,
                  "orthophotoMetresPerPx": round(ortho.metres_per_px, 6), **match.report()}  # fmt: skip
        geo = None
        if ortho.geographic:
            # Longitude/latitude GCPs, as in a recipe: a local metric frame around them (GeoFrame).
            from dtdata.geometry.gcps import GeoFrame

            lon = np.array([w[0] for _, w in match.gcps])
            lat = np.array([w[1] for _, w in match.gcps])
            geo = GeoFrame.around(lat, lon)
            local = geo.to_local(lat, lon)
            gcps = tuple(
                GCP(pixel=p, world=(float(x), float(y)), id=f"ortho{k + 1}", lat=float(la), lon=float(lo))
                for k, (p, (x, y), la, lo) in enumerate(zip([p for p, _ in match.gcps], local, lat, lon, strict=True))
            )
        else:
            gcps = tuple(GCP(pixel=p, world=w, id=f"ortho{k + 1}") for k, (p, w) in enumerate(match.gcps))
        _MATCHES[key] = (gcps, report, geo)
        log.info(
            "%s: %d GCPs from %s (%d inliers of %d matches, %.3f m RMS)",
            flight.field_path, len(gcps), Path(g.orthophoto).name, match.inliers, match.matches, match.rmse_m,
        )  # fmt: skip
    gcps, report, geo = _MATCHES[key]
    flight = dataclasses.replace(flight, gcps=gcps, georeference=dataclasses.replace(g, report=report))
    return flight if geo is None else dataclasses.replace(flight, geo=geo)
