"""The calibration report: honest residuals, leave-one-out errors and warnings for bad GCPs."""

from __future__ import annotations

import re
from pathlib import Path

import cv2
import numpy as np
import pytest
from click.testing import CliRunner

from dtdata.cli import main
from dtdata.errors import CalibrationError, RecipeError
from dtdata.geometry.calibrate import fit_homography
from dtdata.geometry.gcps import GeoFrame
from dtdata.geometry.lens import Lens
from dtdata.geometry.report import calibrate_flight, calibration_report, leave_one_out_errors
from dtdata.recipe import load_recipe
from dtdata.synth.camera import Camera
from tests.conftest import write_recipe

CAM = Camera.from_pose((1920, 1080), (0.0, -40.0, 50.0), pitch=50.0)
SIZE = (1920, 1080)


def _scene_points(n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """n ground points in view, spread over the frame, and their exact pixels."""
    px = rng.uniform([100, 300], [1820, 1000], size=(n, 2))
    return px, CAM.image_to_ground(px)


def test_leave_one_out_error_predicts_the_error_at_held_back_points() -> None:
    # 8 GCPs give 16 coordinates for the homography's 8 parameters. For a least-squares
    # fit with p = 8 of n = 16, the residuals keep (1 - p/n) = 1/2 of the noise variance,
    # an error at a new point has (1 + p/n) = 3/2 of it and a left-out GCP's error about
    # 1 / (1 - p/n) = 2 of it: residual RMS / true error about sqrt(1/3) = 0.58, and
    # leave-one-out RMS / true error about sqrt(4/3) = 1.15.
    rng = np.random.default_rng(0)
    loo_ratio, residual_ratio = [], []
    for _ in range(40):
        px, world = _scene_points(8, rng)
        noisy = world + rng.normal(0, 0.3, world.shape)
        cal = fit_homography(px, noisy)
        rep = calibration_report("f", "flights[0]", cal, None, SIZE)
        # Held-back check points, measured with the same 0.3 m noise.
        cpx, cworld = _scene_points(200, rng)
        measured = cworld + rng.normal(0, 0.3, cworld.shape)
        true_err = np.sqrt(np.mean(np.sum((cal.to_ground(cpx) - measured) ** 2, axis=1)))
        loo_ratio.append(rep["looRmseM"] / true_err)
        residual_ratio.append(rep["rmseM"] / true_err)
        # A GCP left out of the fit is not bent towards: its error is its residual over
        # (1 - its leverage), never below the residuals.
        assert rep["looRmseM"] > rep["rmseM"], rep
    # Within a factor of two of the truth.
    assert 0.5 < np.median(loo_ratio) < 2.0, np.median(loo_ratio)
    # The residuals alone understate the error: the fit has bent towards the noise
    # (a residual that did not would give 1).
    assert np.median(residual_ratio) < 0.8, np.median(residual_ratio)


def test_exact_fit_of_four_points_warns_that_it_hides_errors() -> None:
    px, world = _scene_points(4, np.random.default_rng(1))
    px = np.array([[150, 350], [1800, 330], [1750, 1000], [200, 980.0]])
    cal = fit_homography(px, CAM.image_to_ground(px))
    rep = calibration_report("f", "flights[0]", cal, None, SIZE)
    assert rep["method"] == "exact" and rep["looRmseM"] is None
    assert any("four GCPs give an exact fit" in w for w in rep["warnings"])


def test_a_wrong_gcp_is_named() -> None:
    px, world = _scene_points(8, np.random.default_rng(2))
    world[5] += (3.0, 0.0)
    rep = calibration_report("f", "flights[0]", fit_homography(px, world), None, SIZE, ids=list("abcdefgh"))
    assert rep["gcps"][5]["looErrorM"] > 2.0
    flagged = [w for w in rep["warnings"] if "off the plane of the others" in w]
    assert len(flagged) == 1 and "gcps[5] (id f)" in flagged[0] and "flights[0] (f)" in flagged[0]


def test_gcps_along_a_band_are_badly_conditioned_and_span_little() -> None:
    px = np.array([[100, 500], [1800, 520], [1800, 560], [100, 540], [900, 530], [1300, 535.0]])
    rep = calibration_report("f", "flights[0]", fit_homography(px, CAM.image_to_ground(px)), None, SIZE)
    assert rep["conditionNumber"] > 50
    assert any("badly conditioned" in w for w in rep["warnings"])
    assert any("span" in w and "region of interest" in w for w in rep["warnings"])


def test_too_few_gcps_inside_the_roi() -> None:
    px, world = _scene_points(6, np.random.default_rng(3))
    roi = [(0, 0), (900, 0), (900, 1079), (0, 1079)]
    inside = int((px[:, 0] <= 900).sum())
    rep = calibration_report("f", "flights[0]", fit_homography(px, world), roi, SIZE)
    assert [g["inRoi"] for g in rep["gcps"]] == (px[:, 0] <= 900).tolist()
    if inside < 4:
        assert any(f"only {inside} GCPs lie inside the region of interest" in w for w in rep["warnings"])


def _video_recipe(tmp_path: Path, gcps: list, **extra) -> Path:
    flight = {"id": "f1", "video": "v.mp4", "altitude": 50, "view": "oblique", "gcps": gcps}
    return write_recipe(tmp_path, {"dataset": {"name": "t"}, "flights": [{**flight, **extra}]})


def test_off_image_gcp_is_refused_with_flight_and_gcp(tmp_path: Path) -> None:
    px = np.array([[150, 350], [1800, 330], [1750, 1000], [200, 980], [2100, 600.0]])
    gcps = [{"id": f"p{i}", "pixel": p.tolist(), "world": w.tolist()} for i, (p, w) in enumerate(zip(px, CAM.image_to_ground(px), strict=True))]
    flight = load_recipe(_video_recipe(tmp_path, gcps)).flights[0]
    # A value of the recipe that does not fit the video: a recipe error (exit 2).
    with pytest.raises(RecipeError, match=r"flights\[0\] \(f1\)\.gcps\[4\] \(id p4\)\.pixel: \[2100, 600\] is outside the 1920x1080") as info:
        calibrate_flight(flight, SIZE)
    assert info.value.exit_code == 2


LAT0, LON0 = 48.137, 11.575


def _geo_gcps(n: int = 6) -> tuple[list[dict], np.ndarray, np.ndarray]:
    px, world = _scene_points(n, np.random.default_rng(4))
    lat, lon = GeoFrame(LAT0, LON0).to_geo(world)
    gcps = [{"pixel": p.tolist(), "lat": float(a), "lon": float(o)} for p, a, o in zip(px, lat, lon, strict=True)]
    return gcps, px, world


def test_lat_lon_gcps_become_local_metres(tmp_path: Path) -> None:
    gcps, px, world = _geo_gcps()
    flight = load_recipe(_video_recipe(tmp_path, gcps)).flights[0]
    local = np.array([g.world for g in flight.gcps])
    # The same layout up to the choice of origin (the GCPs' mean position).
    d_local = np.linalg.norm(local[:, None] - local[None], axis=2)
    d_true = np.linalg.norm(world[:, None] - world[None], axis=2)
    assert np.abs(d_local - d_true).max() < 1e-3
    cal, rep = calibrate_flight(flight, SIZE)
    assert rep["rmseM"] < 0.01 and rep["geo"]["latOrigin"] == pytest.approx(LAT0, abs=1e-3)
    lat, lon = flight.geo.to_geo(cal.to_ground(px[:1]))
    assert (lat[0], lon[0]) == (pytest.approx(gcps[0]["lat"], abs=1e-7), pytest.approx(gcps[0]["lon"], abs=1e-7))


def test_swapped_lat_lon_are_caught(tmp_path: Path) -> None:
    gcps, _, _ = _geo_gcps()
    for g in gcps:
        g["lat"], g["lon"] = g["lon"], g["lat"]
    with pytest.raises(RecipeError, match=r"flights\[0\]\.gcps: latitude and longitude look swapped.*residual RMS"):
        load_recipe(_video_recipe(tmp_path, gcps))


def test_four_points_with_measured_distances(tmp_path: Path) -> None:
    px = np.array([[150, 350], [1800, 330], [1750, 1000], [200, 980.0]])
    world = CAM.image_to_ground(px)
    ids = ["A", "B", "C", "D"]
    pairs = [(i, j) for i in range(4) for j in range(i + 1, 4)]
    rng = np.random.default_rng(5)
    dists = [{"between": [ids[i], ids[j]], "m": float(np.linalg.norm(world[i] - world[j]) + rng.normal(0, 0.05))} for i, j in pairs]
    gcps = [{"id": k, "pixel": p.tolist()} for k, p in zip(ids, px, strict=True)]
    flight = load_recipe(_video_recipe(tmp_path, gcps, gcp_distances=dists)).flights[0]
    local = np.array([g.world for g in flight.gcps])
    assert local[0].tolist() == [0.0, 0.0] and abs(local[1, 1]) < 1e-9
    d_local = np.linalg.norm(local[:, None] - local[None], axis=2)
    d_true = np.linalg.norm(world[:, None] - world[None], axis=2)
    assert np.abs(d_local - d_true).max() < 0.2
    cal, rep = calibrate_flight(flight, SIZE)
    assert len(rep["distances"]) == 6 and max(abs(d["residualM"]) for d in rep["distances"]) < 0.2
    assert not any("mirror" in w for w in rep["warnings"])
    # Too few distances to fix the points.
    with pytest.raises(RecipeError, match=r"gcp_distances: 4 distances cannot fix 4 points; expected at least 5"):
        load_recipe(_video_recipe(tmp_path, gcps, gcp_distances=dists[:4]))


def test_lens_distortion_is_undone_before_the_homography(tmp_path: Path) -> None:
    lens = Lens.from_values(1100.0, 1100.0, 959.5, 539.5, [-0.12, 0.03, 0.0, 0.0, 0.0])
    K = CAM.K.copy()
    K[0, 0] = K[1, 1] = 1100.0
    cam = Camera(K, CAM.R, CAM.t, SIZE)
    ideal = np.array([[150, 350], [1800, 330], [1750, 1000], [200, 980], [960, 600], [500, 700], [1400, 450], [1000, 900.0]])
    world = cam.image_to_ground(ideal)
    seen = lens.distort(ideal)
    plain = fit_homography(seen, world)
    undist = fit_homography(seen, world, lens)
    assert plain.rmse_m > 0.2 and undist.rmse_m < 1e-6
    # Back to the reference frame's own (distorted) pixels.
    np.testing.assert_allclose(undist.to_image(world), seen, atol=1e-4)
    gcps = [{"pixel": p.tolist(), "world": w.tolist()} for p, w in zip(seen, world, strict=True)]
    camera = {"fx": 1100, "fy": 1100, "cx": 959.5, "cy": 539.5, "distortion": [-0.12, 0.03, 0.0, 0.0, 0.0]}
    flight = load_recipe(_video_recipe(tmp_path, gcps, camera=camera)).flights[0]
    assert calibrate_flight(flight, SIZE)[1]["rmseM"] < 1e-4
    with pytest.raises(RecipeError, match=r"flights\[0\]\.camera\.distortion: expected 4, 5, 8, 12 or 14 distortion coefficients.*got 3"):
        load_recipe(_video_recipe(tmp_path, gcps, camera={**camera, "distortion": [0.1, 0.0, 0.0]}))


def test_leave_one_out_needs_five_points() -> None:
    px = np.array([[150, 350], [1800, 330], [1750, 1000], [200, 980.0]])
    assert leave_one_out_errors(px, CAM.image_to_ground(px)) is None


def test_cli_prints_the_report_and_writes_the_reference_frame(tmp_path: Path) -> None:
    from dtdata.synth.encode import VideoWriter

    with VideoWriter(tmp_path / "v.mp4", (640, 360), 10.0, 18) as w:
        for _ in range(3):
            w.write(np.full((360, 640, 3), 90, np.uint8))
    px = np.array([[50, 40], [600, 30], [590, 330], [40, 320], [300, 200.0]])
    world = px * [0.05, -0.05]
    world[4] += (0.0, 0.4)
    gcps = [{"id": f"g{i}", "pixel": p.tolist(), "world": q.tolist()} for i, (p, q) in enumerate(zip(px, world, strict=True))]
    recipe = _video_recipe(tmp_path, gcps)
    res = CliRunner().invoke(main, ["calibrate", str(recipe), "--flight", "f1", "--json", str(tmp_path / "c.json"), "--png", str(tmp_path / "c.png")])
    assert res.exit_code == 0, res.output
    assert "5 GCPs, least-squares fit" in res.output and "g4" in res.output and "leave-one-out" in res.output
    assert cv2.imread(str(tmp_path / "c.png")).shape == (360, 640, 3)
    res = CliRunner().invoke(main, ["reference-frame", str(recipe), "--flight", "f1", "--out", str(tmp_path / "ref.png"), "--grid", "100"])
    assert res.exit_code == 0, res.output
    img = cv2.imread(str(tmp_path / "ref.png"))
    assert img.shape == (360, 640, 3)
    assert (img[20:, 100] == [0, 255, 255]).all(axis=1).mean() > 0.9  # a grid line
    assert (np.abs(img[20:, 150].astype(int) - 88) < 10).all(axis=1).mean() > 0.95  # the frame itself
    res = CliRunner().invoke(main, ["calibrate", str(recipe), "--flight", "nope"])
    assert res.exit_code == 2 and "no flight 'nope'; expected one of: f1" in res.output


def test_an_altitude_the_gcps_contradict_is_reported(tmp_path: Path) -> None:
    px, world = _scene_points(8, np.random.default_rng(6))
    gcps = [{"pixel": p.tolist(), "world": w.tolist()} for p, w in zip(px, world, strict=True)]
    good = load_recipe(_video_recipe(tmp_path, gcps)).flights[0]  # altitude 50, as CAM
    _, rep = calibrate_flight(good, SIZE)
    assert rep["camera"]["heightM"] == pytest.approx(50.0, abs=0.01)
    assert rep["camera"]["heightFromGcpsM"] == pytest.approx(50.0, abs=0.1)
    assert rep["camera"]["pitchDeg"] == pytest.approx(50.0, abs=0.05)
    assert not any("altitude" in w for w in rep["warnings"])
    bad = load_recipe(_video_recipe(tmp_path, gcps, altitude=80)).flights[0]
    _, rep = calibrate_flight(bad, SIZE)
    assert any("the GCPs put the camera 50.0 m above the road but altitude is 80 m" in w for w in rep["warnings"])


def test_ransac_leaves_a_blunder_out_and_names_it(tmp_path: Path) -> None:
    px, world = _scene_points(9, np.random.default_rng(7))
    world[2] += (4.0, -2.0)
    gcps = [{"id": f"p{i}", "pixel": p.tolist(), "world": w.tolist()} for i, (p, w) in enumerate(zip(px, world, strict=True))]
    # Least squares keeps the blunder: a fit beyond calibration.max_rmse_m, refused with the report.
    plain = load_recipe(_video_recipe(tmp_path, gcps)).flights[0]
    with pytest.raises(CalibrationError, match=r"residual RMS is 1\.\d\d m, over calibration\.max_rmse_m (?s:.*)gcps\[2\] \(id p2\) is"):
        calibrate_flight(plain, SIZE)
    lenient = load_recipe(_video_recipe(tmp_path, gcps, calibration={"max_rmse_m": 5})).flights[0]
    _, rep = calibrate_flight(lenient, SIZE)
    assert rep["numGcps"] == 9 and rep["rmseM"] > 1.0 and rep["maxRmseM"] == 5
    robust = load_recipe(_video_recipe(tmp_path, gcps, calibration={"fit": "ransac", "ransac_threshold_m": 0.5})).flights[0]
    cal, rep = calibrate_flight(robust, SIZE)
    assert rep["numGcps"] == 8 and rep["rmseM"] < 1e-6
    assert [r["id"] for r in rep["rejected"]] == ["p2"] and rep["rejected"][0]["residualM"] > 4.0
    assert any("RANSAC left out gcps[2] (id p2)" in w for w in rep["warnings"])


def _gcp_dicts(px: np.ndarray, world: np.ndarray) -> list[dict]:
    return [{"id": f"p{i}", "pixel": p.tolist(), "world": w.tolist()} for i, (p, w) in enumerate(zip(px, world, strict=True))]


def test_a_fit_beyond_max_rmse_stops_with_the_whole_report(tmp_path: Path) -> None:
    # GCPs folded back by lens distortion, or points of another frame: the fit leaves tens of metres.
    px, world = _scene_points(8, np.random.default_rng(8))
    world[[1, 5]] = world[[5, 1]]  # two GCPs' world positions swapped
    flight = load_recipe(_video_recipe(tmp_path, _gcp_dicts(px, world))).flights[0]
    with pytest.raises(CalibrationError) as info:
        calibrate_flight(flight, SIZE)
    lines = str(info.value).splitlines()
    assert info.value.exit_code == 1
    assert lines[0].startswith("flights[0] (f1).gcps: calibration failed: the GCPs' residual RMS is ")
    assert re.search(r"over calibration\.max_rmse_m \d+\.\d\d m \(the default: 10 px of ground", lines[0])
    assert "mirror" not in lines[0]
    assert "calibration.fit: ransac" in lines[0] and "raise calibration.max_rmse_m" in lines[0]
    # The report follows: every GCP with its residual.
    assert lines[1] == "flight f1: 8 GCPs, least-squares fit"
    assert sum(line.strip().startswith(("p0 ", "p1 ", "p5 ", "p7 ")) for line in lines) == 4


def test_a_poor_fit_in_a_mirror_frame_says_both(tmp_path: Path) -> None:
    px, world = _scene_points(8, np.random.default_rng(9))
    world[3] += (12.0, -9.0)
    world[:, 1] *= -1  # a y axis that points the wrong way
    flight = load_recipe(_video_recipe(tmp_path, _gcp_dicts(px, world))).flights[0]
    with pytest.raises(CalibrationError) as info:
        calibrate_flight(flight, SIZE)
    first = str(info.value).splitlines()[0]
    assert "calibration failed: the GCPs' residual RMS" in first
    assert "also a mirror image of the pixels (a left-handed ground frame): both were found" in first


def test_a_mirror_frame_that_fits_well_is_still_supported(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    px, world = _scene_points(8, np.random.default_rng(10))
    world[:, 1] *= -1
    flight = load_recipe(_video_recipe(tmp_path, _gcp_dicts(px, world))).flights[0]
    cal, rep = calibrate_flight(flight, SIZE)
    assert rep["rmseM"] < 1e-4 and any("mirror image" in w for w in rep["warnings"])
    assert "mirror image" in caplog.text


def test_max_rmse_default_scales_with_the_ground_size_of_a_pixel(tmp_path: Path) -> None:
    from dtdata.geometry.report import default_max_rmse

    px = np.array([[100, 100], [1800, 100], [1800, 1000], [100, 1000], [900, 500.0]])
    for mpp, expected in ((0.02, 0.5), (0.05, 0.5), (0.1, 1.0), (0.3, 3.0)):
        cal = fit_homography(px, px * [mpp, -mpp])
        assert default_max_rmse(cal) == pytest.approx(expected)
    # A rough but honest fit passes; the same with max_rmse_m set below it stops.
    pts, world = _scene_points(8, np.random.default_rng(11))
    world += np.random.default_rng(12).normal(0, 0.08, world.shape)
    ok = load_recipe(_video_recipe(tmp_path, _gcp_dicts(pts, world))).flights[0]
    assert calibrate_flight(ok, SIZE)[1]["rmseM"] < 0.5
    strict = load_recipe(_video_recipe(tmp_path, _gcp_dicts(pts, world), calibration={"max_rmse_m": 0.01})).flights[0]
    with pytest.raises(CalibrationError, match=r"over calibration\.max_rmse_m 0\.01 m \(as the recipe sets it\)"):
        calibrate_flight(strict, SIZE)


def test_utm_size_gcps_give_the_local_report(tmp_path: Path) -> None:
    px, world = _scene_points(8, np.random.default_rng(13))
    local = load_recipe(_video_recipe(tmp_path, _gcp_dicts(px, world))).flights[0]
    far = load_recipe(_video_recipe(tmp_path, _gcp_dicts(px, world + [512_345.0, 5_432_100.0]))).flights[0]
    (_, a), (_, b) = calibrate_flight(local, SIZE), calibrate_flight(far, SIZE)
    assert b["rmseM"] < 1e-4 and b["camera"] == pytest.approx(a["camera"], abs=1e-3)
    assert b["fitOrigin"] == pytest.approx((world + [512_345.0, 5_432_100.0]).mean(axis=0).tolist())
    assert a["fitOrigin"] == [0.0, 0.0]
    assert [g["looErrorM"] for g in b["gcps"]] == pytest.approx([g["looErrorM"] for g in a["gcps"]], abs=1e-3)


def test_ransac_names_the_same_blunder_in_utm_coordinates(tmp_path: Path) -> None:
    px, world = _scene_points(9, np.random.default_rng(7))
    world[2] += (4.0, -2.0)
    world += (512_345.0, 5_432_100.0)
    robust = load_recipe(_video_recipe(tmp_path, _gcp_dicts(px, world), calibration={"fit": "ransac", "ransac_threshold_m": 0.5})).flights[0]
    _, rep = calibrate_flight(robust, SIZE)
    assert [r["id"] for r in rep["rejected"]] == ["p2"] and rep["rmseM"] < 1e-4
