"""A flight calibrated with latitude/longitude GCPs: the tables carry latitude and longitude."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import dtdata
from dtdata.gcps import GeoFrame
from dtdata.recipe import load_recipe
from dtdata.synth import SynthSpec, render_flight
from tests.conftest import write_recipe

LAT0, LON0 = 36.35, 127.38  # Daejeon


def test_lat_lon_gcps_give_lat_lon_columns(tmp_path: Path) -> None:
    res = render_flight(SynthSpec(seconds=2.0, resolution=(640, 360), seed=8), tmp_path / "flight")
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
