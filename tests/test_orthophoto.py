"""GCPs from an orthophoto: GeoTIFFs read and written, the reference frame matched, and a recipe's
``georeference:`` built against the exact truth of a synthetic flight and its orthophoto."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from click.testing import CliRunner

from dtdata.cli import main
from dtdata.errors import InputError
from dtdata.geometry.calibrate import fit_homography
from dtdata.geometry.orthophoto import read_orthophoto, write_orthophoto
from dtdata.synth import SynthSpec, render_flight

pytest.importorskip("tifffile")


def test_a_geotiff_keeps_its_georeference(tmp_path: Path) -> None:
    img = np.random.default_rng(0).integers(0, 255, (40, 60, 3), np.uint8)
    to_map = np.array([[0.25, 0.0, 500000.125], [0.0, -0.25, 5400000.875]])
    write_orthophoto(tmp_path / "a.tif", img, to_map, epsg=32632)
    o = read_orthophoto(tmp_path / "a.tif")
    assert np.array_equal(o.image, img) and np.allclose(o.to_map, to_map) and o.epsg == 32632
    assert o.metres_per_px == pytest.approx(0.25) and not o.geographic
    assert np.allclose(o.map_of([[0, 0], [59, 39]]), [[500000.125, 5400000.875], [500014.875, 5399991.125]])
    import tifffile

    tifffile.imwrite(tmp_path / "plain.tif", img)
    with pytest.raises(InputError, match=r"plain\.tif: the TIFF has no georeference"):
        read_orthophoto(tmp_path / "plain.tif")
    (tmp_path / "text.tif").write_text("no picture")
    with pytest.raises(InputError, match=r"text\.tif: not a readable TIFF"):
        read_orthophoto(tmp_path / "text.tif")


@pytest.fixture(scope="module")
def flights(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """A 50 m oblique flight with its orthophoto, and the orthophoto of another road."""
    root = tmp_path_factory.mktemp("ortho")
    spec = SynthSpec(altitude=50, view="oblique", seconds=1, fps=5, resolution=(960, 540), seed=5)
    render_flight(spec, root / "site", orthophoto_m_per_px=0.1)
    render_flight(SynthSpec(seconds=0.2, fps=5, resolution=(320, 180), seed=9), root / "other", orthophoto_m_per_px=0.1)
    return root / "site", root / "other"


def _recipe(site: Path, ortho: Path, name: str, keep_gcps: bool = False) -> Path:
    r = yaml.safe_load((site / "recipe.yaml").read_text())
    f = r["flights"][0]
    if not keep_gcps:
        f.pop("gcps")
    f["georeference"] = {"orthophoto": str(ortho)}
    r["dataset"]["output"] = f"build-{name}"
    path = site / f"{name}.yaml"
    path.write_text(yaml.safe_dump(r))
    return path


def test_gcps_from_the_orthophoto_calibrate_the_flight_within_ten_centimetres(flights: tuple[Path, Path]) -> None:
    site, _ = flights
    recipe = _recipe(site, site / "orthophoto.tif", "ortho")
    r = CliRunner().invoke(main, ["calibrate", str(recipe), "--flight", "synth", "--json", str(site / "cal.json")])
    assert r.exit_code == 0, r.output
    assert "GCPs from the orthophoto orthophoto.tif" in r.output
    rep = json.loads((site / "cal.json").read_text())
    assert rep["georeference"]["used"] and rep["georeference"]["inliers"] >= 30 and rep["numGcps"] >= 12
    exact = yaml.safe_load((site / "recipe.yaml").read_text())["flights"][0]["gcps"]
    truth = fit_homography([g["pixel"] for g in exact], [g["world"] for g in exact])
    found = fit_homography([g["pixel"] for g in rep["gcps"]], [g["world"] for g in rep["gcps"]])
    # Over the lower two thirds of the oblique frame (the road the GCPs of the render cover).
    grid = np.stack(np.meshgrid(np.linspace(0, 959, 16), np.linspace(180, 539, 8)), -1).reshape(-1, 2)
    err = np.hypot(*(found.to_ground(grid) - truth.to_ground(grid)).T)
    assert np.sqrt(np.mean(err**2)) <= 0.10, err.max()


def test_a_build_with_georeference_records_the_match(flights: tuple[Path, Path]) -> None:
    site, _ = flights
    recipe = _recipe(site, site / "orthophoto.tif", "built")
    r = CliRunner().invoke(main, ["-q", "build", str(recipe)])
    assert r.exit_code == 0, r.output
    manifest = json.loads((site / "build-built" / "synth" / "manifest.json").read_text())
    geo = manifest["calibration"]["georeference"]
    assert geo["used"] and geo["orthophoto"] == str((site / "orthophoto.tif").resolve())
    assert manifest["calibration"]["numGcps"] == geo["gcps"] >= 12


def test_an_orthophoto_of_another_road_is_refused_and_gcps_win_over_one(flights: tuple[Path, Path]) -> None:
    site, other = flights
    recipe = _recipe(site, other / "orthophoto.tif", "wrong")
    r = CliRunner().invoke(main, ["calibrate", str(recipe), "--flight", "synth"])
    assert r.exit_code == 1, r.output
    line = [ln for ln in r.output.splitlines() if ln.startswith("Error: ")][0]
    assert "other/orthophoto.tif: " in line and ("match is poor" in line or "matches with the reference frame" in line)
    both = _recipe(site, other / "orthophoto.tif", "both", keep_gcps=True)
    r = CliRunner().invoke(main, ["calibrate", str(both), "--flight", "synth"])
    assert r.exit_code == 0, r.output
    assert "the gcps are used, the orthophoto is not" in r.output


def test_a_large_orthophoto_is_matched_coarse_then_fine(flights: tuple[Path, Path]) -> None:
    """An orthophoto over ``max_pixels``: a reduced copy finds the frame, the part around it gives GCPs
    as good as those of the whole picture."""
    from dtdata.geometry.orthophoto import match_orthophoto
    from dtdata.video.decode import iter_frames

    site, _ = flights
    ortho = read_orthophoto(site / "orthophoto.tif")
    ref = next(iter(iter_frames(site / "video.mp4", 0, 1)))[1]
    exact = yaml.safe_load((site / "recipe.yaml").read_text())["flights"][0]["gcps"]
    truth = fit_homography([g["pixel"] for g in exact], [g["world"] for g in exact])
    grid = np.stack(np.meshgrid(np.linspace(0, 959, 16), np.linspace(180, 539, 8)), -1).reshape(-1, 2)
    for max_pixels in (1e9, ortho.image.shape[0] * ortho.image.shape[1] / 4):
        m = match_orthophoto(ref, ortho, max_pixels=max_pixels)
        found = fit_homography([p for p, _ in m.gcps], [w for _, w in m.gcps])
        err = np.hypot(*(found.to_ground(grid) - truth.to_ground(grid)).T)
        assert np.sqrt(np.mean(err**2)) <= 0.10 and m.inliers >= 30, (max_pixels, m.report())


def test_a_longitude_latitude_orthophoto_gives_latitude_longitude_gcps(flights: tuple[Path, Path]) -> None:
    """The flight's orthophoto re-labelled in WGS84 degrees around a place: the GCPs come out as
    latitude/longitude (a local frame around them, as for lat/lon GCPs in a recipe), and they put the
    frame's pixels where the exact calibration does, within ten centimetres."""
    from dtdata.geometry.gcps import GeoFrame

    site, _ = flights
    metric = read_orthophoto(site / "orthophoto.tif")
    place = GeoFrame(48.137, 11.575)
    lat_e, lon_e = place.to_geo(np.array([[100.0, 0.0]]))
    lat_n, lon_n = place.to_geo(np.array([[0.0, 100.0]]))
    lat_0, lon_0 = place.to_geo(np.array([[0.0, 0.0]]))
    deg = np.array([[(lon_e[0] - lon_0[0]) / 100, 0.0, lon_0[0]], [0.0, (lat_n[0] - lat_0[0]) / 100, lat_0[0]]])
    to_deg = deg[:, :2] @ metric.to_map  # metres -> degrees, after pixels -> metres
    to_deg[:, 2] += deg[:, 2]
    write_orthophoto(site / "degrees.tif", metric.image, to_deg, geographic=True)
    o = read_orthophoto(site / "degrees.tif")
    assert o.geographic and o.epsg == 4326 and o.metres_per_px == pytest.approx(0.1, rel=0.05)
    recipe = _recipe(site, site / "degrees.tif", "degrees")
    r = CliRunner().invoke(main, ["calibrate", str(recipe), "--flight", "synth", "--json", str(site / "deg.json")])
    assert r.exit_code == 0, r.output
    rep = json.loads((site / "deg.json").read_text())
    assert rep["geo"] is not None and rep["georeference"]["rmseM"] < 0.1
    local = GeoFrame(rep["geo"]["latOrigin"], rep["geo"]["lonOrigin"])
    exact = yaml.safe_load((site / "recipe.yaml").read_text())["flights"][0]["gcps"]
    truth = fit_homography([g["pixel"] for g in exact], [g["world"] for g in exact])
    found = fit_homography([g["pixel"] for g in rep["gcps"]], [g["world"] for g in rep["gcps"]])
    grid = np.stack(np.meshgrid(np.linspace(0, 959, 16), np.linspace(180, 539, 8)), -1).reshape(-1, 2)
    lat_t, lon_t = place.to_geo(truth.to_ground(grid))
    err = place.to_local(*local.to_geo(found.to_ground(grid))) - place.to_local(lat_t, lon_t)
    assert np.sqrt(np.mean(np.sum(err**2, axis=1))) <= 0.10
