"""Builds with latitude/longitude GCPs (latitude/longitude columns) and with a lens model."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import dtdata
from dtdata.evaluate import evaluate_kinematics
from dtdata.geometry.gcps import GeoFrame
from dtdata.recipe import load_recipe
from dtdata.synth import SynthResult, SynthSpec, render_flight
from tests.conftest import write_recipe

LAT0, LON0 = 36.35, 127.38  # Daejeon


@pytest.fixture(scope="module")
def res(tmp_path_factory: pytest.TempPathFactory) -> SynthResult:
    return render_flight(SynthSpec(seconds=2.0, resolution=(640, 360), seed=8), tmp_path_factory.mktemp("flight"))


def test_lat_lon_gcps_give_lat_lon_columns(tmp_path: Path, res: SynthResult) -> None:
    scene = GeoFrame(LAT0, LON0)
    lat, lon = scene.to_geo(np.array([w for _, w in res.gcps]))
    gcps = [{"pixel": list(p), "lat": float(a), "lon": float(o)} for (p, _), a, o in zip(res.gcps, lat, lon, strict=True)]
    recipe = write_recipe(
        tmp_path,
        {"dataset": {"name": "geo"}, "flights": [{"id": "g1", "video": str(res.video), "altitude": 50, "view": "top-down", "gcps": gcps}]},
    )
    out = dtdata.build(recipe)
    tracks, _, rec = dtdata.load(out.recordings[0].folder)
    assert len(tracks) > 0 and tracks.latitude.notna().all() and tracks.longitude.notna().all()
    assert rec.loc[0, "latOrigin"] == pytest.approx(np.mean(lat)) and rec.loc[0, "lonOrigin"] == pytest.approx(np.mean(lon))
    # Latitude/longitude of each row are its scene position on the globe.
    flight = load_recipe(recipe).flights[0]
    back = flight.geo.to_local(tracks.latitude, tracks.longitude)
    np.testing.assert_allclose(back, tracks[["xCenter", "yCenter"]].to_numpy(), atol=1e-6)
    t_lat, t_lon = scene.to_geo(tracks[["xCenter", "yCenter"]].to_numpy() + scene.to_local([np.mean(lat)], [np.mean(lon)]))
    assert np.abs(t_lat - tracks.latitude).max() < 1e-6 and np.abs(t_lon - tracks.longitude).max() < 1e-6
    assert dtdata.validate(out.recordings[0].folder).ok


def test_a_lens_model_runs_through_the_build(tmp_path: Path, res: SynthResult) -> None:
    K = res.camera.K
    camera = {"fx": float(K[0, 0]), "fy": float(K[1, 1]), "cx": float(K[0, 2]), "cy": float(K[1, 2]), "distortion": [0.0, 0.0, 0.0, 0.0, 0.0]}
    gcps = [{"pixel": list(p), "world": list(w)} for p, w in res.gcps]
    recipe = write_recipe(
        tmp_path,
        {"dataset": {"name": "lens"}, "flights": [{"id": "l1", "video": str(res.video), "truth": str(res.truth), "altitude": 50, "view": "top-down", "gcps": gcps, "camera": camera}]},
    )
    out = dtdata.build(recipe)
    folder = out.recordings[0].folder
    report = json.loads((folder / "calibration.json").read_text())
    assert report["camera"]["focalPx"] == pytest.approx(K[0, 0], abs=0.01)
    assert report["camera"]["heightM"] == pytest.approx(50.0, rel=1e-3)
    m = evaluate_kinematics(folder)
    assert m["foundFraction"] >= 0.8 and m["positionErrorMedianM"] < 0.3, m
