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
    # Independently of the projection code: on the WGS84 ellipsoid, a degree of latitude
    # at the origin is M * pi / 180 m north and a degree of longitude N * cos(lat) * pi / 180 m
    # east (M, N: its radii of curvature). Within 60 m of the origin the terms this leaves
    # out are under x² tan(lat) / 2N = 0.2 mm; a sphere instead of the ellipsoid puts a
    # row 40 m east of the origin 0.1 m off.
    a, f = 6378137.0, 1 / 298.257223563
    e2 = f * (2 - f)
    phi = np.radians(rec.loc[0, "latOrigin"])
    w = 1 - e2 * np.sin(phi) ** 2
    m_north, n_east = a * (1 - e2) / w**1.5, a / np.sqrt(w)
    east = n_east * np.cos(phi) * np.radians(tracks.longitude - rec.loc[0, "lonOrigin"])
    north = m_north * np.radians(tracks.latitude - rec.loc[0, "latOrigin"])
    assert np.hypot(tracks.xCenter, tracks.yCenter).max() < 60.0
    assert np.abs(east - tracks.xCenter).max() < 1e-3 and np.abs(north - tracks.yCenter).max() < 1e-3
    assert dtdata.validate(out.recordings[0].folder).ok
    # lanes.geojson is in WGS84 longitude/latitude, each vertex the lane's ground point on the globe.
    lanes = json.loads((out.recordings[0].folder / "lanes.geojson").read_text())
    assert lanes["dtdataCoordinates"] == "wgs84" and lanes["features"]
    for feature in lanes["features"]:
        lon_lat = np.array(feature["geometry"]["coordinates"])
        ground = np.c_[feature["properties"]["x"], feature["properties"]["y"]]
        np.testing.assert_allclose(flight.geo.to_local(lon_lat[:, 1], lon_lat[:, 0]), ground, atol=2e-3)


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
