"""Ground point of a vehicle: camera recovered from the GCPs, footprint centre from its box."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from dtdata.geometry.calibrate import box_anchor, fit_homography
from dtdata.geometry.ground import (
    CameraGeometry,
    camera_from_calibration,
    cuboid_boxes,
    fit_class,
    footprint_candidates,
    footprint_centres,
)
from dtdata.synth import SynthResult, SynthSpec, render_flight
from dtdata.synth.camera import Camera
from dtdata.vehicles import VEHICLE_DIMS_M

SIZE = (1920, 1080)


def _cal(cam: Camera):
    px = np.array([[100, 300], [1800, 300], [1800, 1000], [100, 1000], [900, 650], [500, 400.0]])
    return fit_homography(px, cam.image_to_ground(px))


@pytest.mark.parametrize("altitude, pitch", [(30.0, 45.0), (50.0, 60.0), (80.0, 50.0)])
def test_oblique_camera_is_recovered_from_the_homography_alone(altitude: float, pitch: float) -> None:
    back = altitude / np.tan(np.radians(pitch))
    cam = Camera.from_pose(SIZE, (0.0, -back, altitude), pitch=pitch)
    geo = camera_from_calibration(_cal(cam), SIZE, "oblique")
    assert geo.height_m == pytest.approx(altitude, rel=1e-3)
    assert geo.pitch_deg == pytest.approx(pitch, abs=0.05)
    np.testing.assert_allclose(geo.K[0, 0], cam.K[0, 0], rtol=1e-3)


def test_top_down_camera_takes_its_scale_from_the_altitude() -> None:
    cam = Camera.from_pose(SIZE, (3.0, 1.0, 50.0), pitch=90.0)
    geo = camera_from_calibration(_cal(cam), SIZE, "top-down", altitude=50.0)
    assert geo.height_m == pytest.approx(50.0, rel=1e-6)
    np.testing.assert_allclose(geo.center[:2], [3.0, 1.0], atol=1e-3)
    np.testing.assert_allclose(geo.K[0, 0], cam.K[0, 0], rtol=1e-4)
    # With a pitch given, the focal length follows from it.
    cam2 = Camera.from_pose(SIZE, (0.0, -30.0, 40.0), pitch=53.0)
    geo2 = camera_from_calibration(_cal(cam2), SIZE, "oblique", pitch=53.0)
    assert geo2.height_m == pytest.approx(40.0, rel=1e-3)


def _vehicles(n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    xy = np.c_[rng.uniform(-25, 25, n), rng.uniform(-9, 9, n)]
    heading = rng.choice([0.0, 180.0], n) + rng.normal(0, 3, n)
    dims = np.array(VEHICLE_DIMS_M["car"]) * rng.uniform(0.92, 1.08, (n, 3))
    return xy, heading, dims


def test_footprint_removes_the_oblique_bias_of_bottom_center() -> None:
    cam = Camera.from_pose(SIZE, (0.0, -42.0, 50.0), pitch=50.0)
    cal = _cal(cam)
    geo = camera_from_calibration(cal, SIZE, "oblique")
    xy, heading, dims = _vehicles(200, np.random.default_rng(0))
    boxes = cuboid_boxes(geo, xy, heading, dims)
    bottom = cal.to_ground(box_anchor(boxes, "bottom-center", "oblique"))
    prior = np.tile(VEHICLE_DIMS_M["car"], (len(xy), 1))
    start = cal.to_ground(box_anchor(boxes, "center", "oblique"))
    fit, sizes = footprint_centres(geo, boxes, heading, prior, start)
    bias_bottom = np.linalg.norm((bottom - xy).mean(0))
    bias_fit = np.linalg.norm((fit - xy).mean(0))
    assert bias_bottom > 0.6  # about half a car width
    assert bias_fit < 0.5 * bias_bottom and bias_fit < 0.05
    assert np.sqrt(np.mean(np.sum((fit - xy) ** 2, 1))) < 0.15
    assert np.median(np.abs(sizes[:, 0] - dims[:, 0])) < 0.3


def test_a_missed_vehicle_side_does_not_drag_the_footprint() -> None:
    cam = Camera.from_pose(SIZE, (0.0, -42.0, 50.0), pitch=50.0)
    cal = _cal(cam)
    geo = camera_from_calibration(cal, SIZE, "oblique")
    xy, heading, dims = _vehicles(50, np.random.default_rng(1))
    boxes = cuboid_boxes(geo, xy, heading, dims)
    boxes[:, 3] -= 15.0  # the detector lost the lower 15 px (a side the colour of the road)
    prior = np.tile(VEHICLE_DIMS_M["car"], (len(xy), 1))
    fit, _ = footprint_centres(geo, boxes, heading, prior, cal.to_ground(box_anchor(boxes, "center", "x")))
    assert np.median(np.linalg.norm(fit - xy, axis=1)) < 0.2


def test_a_track_tells_a_van_from_a_car_of_the_same_length_by_its_height() -> None:
    cam = Camera.from_pose(SIZE, (0.0, -42.0, 50.0), pitch=50.0)
    cal = _cal(cam)
    geo = camera_from_calibration(cal, SIZE, "oblique")
    rng = np.random.default_rng(3)
    # One vehicle crossing the view at 25 m/s, 30 fps, 1 px of box noise.
    n = 60
    xy = np.c_[np.linspace(-25, 25, n), np.full(n, -5.25)]
    heading = np.zeros(n)
    for dims, want in (((5.1, 2.0, 2.4), "van"), ((5.1, 1.85, 1.5), "car")):
        boxes = cuboid_boxes(geo, xy, heading, np.tile(dims, (n, 1))) + rng.normal(0, 1.0, (n, 4))
        start = cal.to_ground(box_anchor(boxes, "center", "oblique"))
        # Both are 5.1 m long: a car by size ("car" up to 5.4 m).
        cls, fits = fit_class(geo, boxes, heading, start, "car")
        assert cls == want
        best = np.arange(n), fits.best
        assert np.median(np.linalg.norm(fits.xy[best] - xy, axis=1)) < 0.15
        # The height comes out near the truth (a car's prior keeps the van at 1.5 m).
        assert np.median(fits.dims[best][:, 2]) == pytest.approx(dims[2], abs=0.25)


@pytest.mark.parametrize("seed", range(4))
def test_boxes_with_an_edge_off_do_not_make_a_car_a_van(seed: int) -> None:
    # 80 m oblique, a 1.43 m tall car: 40 % of its boxes hold a neighbour's
    # piece at one end (30 px), 30 % reach 8 px too low. Fits that leave an
    # edge out explain such boxes with a van's height as well as with a car's,
    # so only the fits with all four edges tell the class (with the least
    # misfit of any fit, 7 of 10 seeds gave a van).
    cam = Camera.from_pose(SIZE, (0.0, -67.0, 80.0), pitch=50.0)
    cal = _cal(cam)
    geo = camera_from_calibration(cal, SIZE, "oblique")
    rng = np.random.default_rng(seed)
    n = 60
    xy = np.c_[np.linspace(-25, 25, n), np.full(n, -5.25)]
    heading = np.zeros(n)
    boxes = cuboid_boxes(geo, xy, heading, np.tile((4.7, 1.7, 1.43), (n, 1))) + rng.normal(0, 1.0, (n, 4))
    boxes[rng.random(n) < 0.4, 0] -= 30.0
    boxes[rng.random(n) < 0.3, 3] += 8.0
    start = cal.to_ground(box_anchor(boxes, "center", "oblique"))
    assert fit_class(geo, boxes, heading, start, "car")[0] == "car"


@pytest.fixture(scope="module")
def oblique_flight(tmp_path_factory: pytest.TempPathFactory) -> SynthResult:
    spec = SynthSpec(view="oblique", seconds=0.5, resolution=(960, 540), seed=4, density="dense", jitter=0.0)
    return render_flight(spec, tmp_path_factory.mktemp("obl"))


def test_footprint_matches_the_truth_of_a_rendered_flight(oblique_flight: SynthResult) -> None:
    """Boxes of the rendered vehicles (truth boxes): footprint vs bottom-center against the true centres."""
    t = pd.read_parquet(oblique_flight.truth)
    t = t[t.visibility >= 0.999]
    b = t[["bboxLeft", "bboxTop", "bboxWidth", "bboxHeight"]].to_numpy()
    boxes = np.c_[b[:, :2], b[:, :2] + b[:, 2:]]
    cal = fit_homography([p for p, _ in oblique_flight.gcps], [w for _, w in oblique_flight.gcps])
    geo = camera_from_calibration(cal, (960, 540), "oblique", altitude=50.0)
    truth = t[["xCenter", "yCenter"]].to_numpy()
    bottom = cal.to_ground(box_anchor(boxes, "bottom-center", "oblique"))
    prior = np.array([VEHICLE_DIMS_M[c] for c in t["class"]])
    fit, _ = footprint_centres(geo, boxes, t.heading.to_numpy(), prior, cal.to_ground(box_anchor(boxes, "center", "x")))
    bias_bottom = np.linalg.norm((bottom - truth).mean(0))
    bias_fit = np.linalg.norm((fit - truth).mean(0))
    assert len(t) > 20
    assert bias_fit < 0.5 * bias_bottom
    assert np.sqrt(np.mean(np.sum((fit - truth) ** 2, 1))) < 0.2


def test_a_neighbours_strip_is_left_out_by_the_edge_that_reaches_into_its_box() -> None:
    """Oblique view, two cars in neighbouring lanes: the far car's box takes a strip
    of the near car's roof. Its bottom edge, which reaches into the near car's box,
    is left out; without such evidence all four edges are kept."""
    from dtdata.geometry.edges import reaches_below, resolve_edges
    from dtdata.types import TrackedBoxes

    cam = Camera.from_pose(SIZE, (0.0, -42.0, 50.0), pitch=50.0)
    cal = _cal(cam)
    geo = camera_from_calibration(cal, SIZE, "oblique")
    n = 30
    x = np.linspace(-20.0, 20.0, n)
    far = np.c_[x, np.full(n, 1.75)]
    near = np.c_[x + 0.5, np.full(n, -1.75)]
    heading = np.zeros(n)
    dims = np.tile(VEHICLE_DIMS_M["car"], (n, 1))
    far_boxes = cuboid_boxes(geo, far, heading, dims)
    near_boxes = cuboid_boxes(geo, near, heading, dims)
    assert np.all(far_boxes[:, 3] < near_boxes[:, 1] + 3)  # they meet in the picture
    joined = far_boxes.copy()
    joined[:, 3] = near_boxes[:, 1] + 8.0  # 8 px of the near car's roof
    frames = np.arange(n)
    tracked = TrackedBoxes(
        frame=np.r_[frames, frames],
        track_id=np.r_[np.ones(n, int), np.full(n, 2)],
        boxes_ref=np.r_[joined, near_boxes],
        boxes_frame=np.r_[joined, near_boxes],
    )
    sel = tracked.track_id == 1
    reaches = reaches_below(tracked)
    below = reaches[sel]
    assert below.all()
    assert not reaches[~sel].any()  # the near car's box is not suspect
    prior = np.tile(VEHICLE_DIMS_M["car"], (n, 1))
    start = cal.to_ground(box_anchor(joined, "center", "oblique"))
    fits = footprint_candidates(geo, joined, heading, prior, start)
    assert np.all(fits.best != 0)  # one edge is off: a variant without an edge wins
    xy, sizes = resolve_edges(fits, below)
    assert np.max(np.linalg.norm(xy - far, axis=1)) < 0.15
    assert np.max(np.abs(sizes[:, 0] - dims[:, 0])) < 0.3
    # Without the near car's box there is no telling which edge is off: all four
    # count, never the wrong edge's fit (a vehicle's height away).
    alone, _ = resolve_edges(fits, np.zeros(n, bool))
    np.testing.assert_allclose(alone, fits.xy[:, 0])
    wrong = np.linalg.norm(fits.xy[:, 1] - far, axis=1)
    assert np.all(np.linalg.norm(alone - far, axis=1) < wrong)


def test_a_box_that_loses_its_bottom_is_fitted_without_it_by_the_tracks_whole_boxes() -> None:
    """Oblique view, one car: for part of the track its box loses its lower third
    (the car's side as grey as the road). Its top edge stays where the track's whole
    boxes put it, its bottom does not: the fit without the bottom edge is used."""
    from dtdata.geometry.edges import resolve_edges

    cam = Camera.from_pose(SIZE, (0.0, -42.0, 50.0), pitch=50.0)
    cal = _cal(cam)
    geo = camera_from_calibration(cal, SIZE, "oblique")
    n = 40
    truth = np.c_[np.linspace(-20.0, 20.0, n), np.full(n, 1.75)]
    heading = np.zeros(n)
    dims = np.tile(VEHICLE_DIMS_M["car"], (n, 1))
    boxes = cuboid_boxes(geo, truth, heading, dims)
    cut = np.zeros(n, bool)
    cut[5:15] = cut[25:] = True
    boxes[cut, 3] -= 0.35 * (boxes[cut, 3] - boxes[cut, 1])
    start = cal.to_ground(box_anchor(boxes, "center", "oblique"))
    fits = footprint_candidates(geo, boxes, heading, dims, start)
    assert np.all(fits.best[cut] != 0) and np.all(fits.best[~cut] == 0)
    frames = np.arange(n)
    xy, _ = resolve_edges(fits, np.zeros(n, bool), boxes, frames)
    err = np.linalg.norm(xy - truth, axis=1)
    four = np.linalg.norm(fits.xy[:, 0] - truth, axis=1)
    top = np.linalg.norm(fits.xy[:, 1] - truth, axis=1)
    assert np.all(err[cut] < four[cut]) and np.all(err[cut] < top[cut])
    np.testing.assert_allclose(xy[~cut], fits.xy[~cut, 0])
    # Without the track's boxes nothing tells which edge is off: all four count.
    alone, _ = resolve_edges(fits, np.zeros(n, bool))
    np.testing.assert_allclose(alone, fits.xy[:, 0])


def test_a_box_that_a_neighbours_piece_makes_too_long_is_refitted_with_the_tracks_length() -> None:
    """Oblique view, one car driving +x: for 15 frames a piece of the car ahead joins
    the front of its box. The fit with all four edges takes it for a longer vehicle;
    the track's usual length and the rear edge place it again."""
    from dtdata.geometry.edges import resolve_edges, resolve_lengths

    cam = Camera.from_pose(SIZE, (0.0, -42.0, 50.0), pitch=50.0)
    cal = _cal(cam)
    geo = camera_from_calibration(cal, SIZE, "oblique")
    n = 60
    truth = np.c_[np.linspace(-25.0, 25.0, n), np.full(n, -5.25)]
    heading = np.zeros(n)
    dims = np.tile(VEHICLE_DIMS_M["car"], (n, 1))
    boxes = cuboid_boxes(geo, truth, heading, dims)
    front = 2 if boxes[-1, 2] > boxes[0, 2] else 0  # the box edge that leads in the picture
    joined = np.zeros(n, bool)
    joined[20:35] = True
    boxes[joined, front] += 25.0 if front == 2 else -25.0
    frames = np.arange(n)
    start = cal.to_ground(box_anchor(boxes, "center", "oblique"))
    fits = footprint_candidates(geo, boxes, heading, dims, start)
    xy0, dims0 = resolve_edges(fits, np.zeros(n, bool), boxes, frames)
    xy, fitted = resolve_lengths(geo, boxes, boxes, frames, heading, xy0, dims0)
    before = np.linalg.norm(xy0 - truth, axis=1)
    after = np.linalg.norm(xy - truth, axis=1)
    assert before[joined].min() > 0.5
    assert after[joined].max() < 0.1
    assert np.median(fitted[joined, 0]) == pytest.approx(VEHICLE_DIMS_M["car"][0], abs=0.15)
    np.testing.assert_array_equal(xy[~joined], xy0[~joined])
    # Joined for most of its life, the joined length is the usual one: the shorter
    # boxes are the vehicle's own and are kept as they are.
    most = np.ones(n, bool)
    most[20:35] = False
    long_boxes = cuboid_boxes(geo, truth, heading, dims)
    long_boxes[most, front] += 25.0 if front == 2 else -25.0
    fits = footprint_candidates(geo, long_boxes, heading, dims, start)
    xy0, dims0 = resolve_edges(fits, np.zeros(n, bool), long_boxes, frames)
    xy, _ = resolve_lengths(geo, long_boxes, long_boxes, frames, heading, xy0, dims0)
    np.testing.assert_array_equal(xy, xy0)


# -- large coordinates and inputs the fit cannot explain --------------------------------

_UTM = np.array([512_345.0, 5_432_100.0])


@pytest.mark.parametrize("view, pose, pitch", [("oblique", (0.0, -42.0, 50.0), 50.0), ("top-down", (3.0, 1.0, 50.0), 90.0)])
def test_the_camera_of_utm_size_coordinates_is_the_local_one(view: str, pose: tuple, pitch: float) -> None:
    # Fitted in UTM numbers, the camera came out tilted (pitch -89.8 instead of 90) and the
    # positions metres off; fitted about the GCPs' centroid it is the local frame's camera.
    cam = Camera.from_pose(SIZE, pose, pitch=pitch)
    px = np.array([[100, 300], [1800, 300], [1800, 1000], [100, 1000], [900, 650], [500, 400.0]])
    local = camera_from_calibration(fit_homography(px, cam.image_to_ground(px)), SIZE, view, altitude=50.0)
    far = camera_from_calibration(fit_homography(px, cam.image_to_ground(px) + _UTM), SIZE, view, altitude=50.0)
    assert far.height_m == pytest.approx(local.height_m, abs=1e-6)
    assert far.pitch_deg == pytest.approx(local.pitch_deg, abs=1e-4)
    np.testing.assert_allclose(far.center[:2] - _UTM, local.center[:2], atol=1e-5)
    xy, heading, dims = _vehicles(20, np.random.default_rng(2))
    np.testing.assert_allclose(cuboid_boxes(far, xy + _UTM, heading, dims), cuboid_boxes(local, xy, heading, dims), atol=1e-4)


def test_an_origin_behind_the_camera_does_not_flip_it() -> None:
    # A local frame whose origin lies 3 km behind the drone (under the recentring distance):
    # the camera must face the GCPs, not the origin.
    cam = Camera.from_pose(SIZE, (0.0, -42.0, 50.0), pitch=50.0)
    px = np.array([[100, 300], [1800, 300], [1800, 1000], [100, 1000], [900, 650], [500, 400.0]])
    geo = camera_from_calibration(fit_homography(px, cam.image_to_ground(px) + [0.0, 3000.0]), SIZE, "oblique", altitude=50.0)
    assert geo.pitch_deg == pytest.approx(50.0, abs=1e-3) and geo.height_m == pytest.approx(50.0, abs=1e-3)


def test_the_footprint_fit_never_raises_and_names_the_boxes_it_could_not_fit() -> None:
    cam = Camera.from_pose(SIZE, (0.0, -42.0, 50.0), pitch=50.0)
    geo = camera_from_calibration(_cal(cam), SIZE, "oblique")
    xy, heading, dims = _vehicles(6, np.random.default_rng(3))
    boxes = cuboid_boxes(geo, xy, heading, dims)
    boxes[1] = np.nan  # a box of NaN
    heading[2] = np.inf  # a heading of infinity
    boxes[3] = [500.0, 500.0, 500.0, 500.0]  # a box of no size
    prior = np.tile(VEHICLE_DIMS_M["car"], (len(xy), 1))
    start = xy + 0.3
    fits = footprint_candidates(geo, boxes, heading, prior, start)
    assert fits.failed.tolist()[:3] == [False, True, True]
    np.testing.assert_allclose(fits.xy[1, 0], start[1])  # a failed box keeps its starting point
    fit, sizes = footprint_centres(geo, boxes, heading, prior, start)
    assert np.isfinite(fit).all() and np.isfinite(sizes).all()
    assert np.linalg.norm(fit[[0, 4, 5]] - xy[[0, 4, 5]], axis=1).max() < 0.2
    # A camera that sees nothing (all zeros, NaN): every box fails, nothing raises.
    for K in (np.zeros((3, 3)), np.full((3, 3), np.nan)):
        broken = CameraGeometry(K, geo.R, geo.t)
        fits = footprint_candidates(broken, boxes, heading, prior, start)
        assert fits.failed.all() and np.array_equal(fits.xy[:, 0], start)
        assert fit_class(broken, boxes, heading, start, "car")[1].failed.all()


def test_ground_points_fall_back_to_the_box_centre_and_flag_it(tmp_path) -> None:
    from dtdata.recipe import parse_recipe
    from dtdata.stages.positions import ground_points

    cam = Camera.from_pose(SIZE, (0.0, -42.0, 50.0), pitch=50.0)
    cal = _cal(cam)
    geo = camera_from_calibration(cal, SIZE, "oblique")
    recipe = {"dataset": {"name": "t"}, "flights": [{"id": "f1", "video": "v.mp4", "altitude": 50, "view": "oblique",
              "gcps": [{"pixel": p.tolist(), "world": w.tolist()} for p, w in zip(cal.pixels, cal.world, strict=True)]}]}
    flight = parse_recipe(recipe, tmp_path).flights[0]
    n = 30
    xy = np.c_[np.linspace(-20, 10, n), np.full(n, 3.0)]
    boxes = cuboid_boxes(geo, xy, np.zeros(n), np.tile(VEHICLE_DIMS_M["car"], (n, 1)))
    frames = np.arange(n)
    args = (np.zeros(2), 30.0, np.zeros(n, bool))
    good, _, _, _, fallback = ground_points(flight, boxes, frames, cal, geo, *args)
    assert not fallback.any() and np.linalg.norm(good - xy, axis=1).max() < 0.3
    broken = CameraGeometry(np.full((3, 3), np.nan), geo.R, geo.t)
    ground, _, fitted, noise, fallback = ground_points(flight, boxes, frames, cal, broken, *args)
    centres = cal.to_ground(box_anchor(boxes, "center", "oblique"))
    assert fallback.all() and np.allclose(ground, centres) and np.isfinite(noise).all() and fitted is not None


def test_rows_of_a_failed_footprint_fit_are_flagged_in_the_tracks_table(tmp_path) -> None:
    from pathlib import Path

    from dtdata.dataset.tables import tracks_table
    from dtdata.recipe import parse_recipe
    from dtdata.stages.positions import track_kinematics
    from dtdata.types import FrameTransform, TrackedBoxes
    from dtdata.video.decode import VideoInfo

    cam = Camera.from_pose(SIZE, (0.0, -42.0, 50.0), pitch=50.0)
    cal = _cal(cam)
    geo = camera_from_calibration(cal, SIZE, "oblique")
    recipe = {"dataset": {"name": "t"}, "flights": [{"id": "f1", "video": "v.mp4", "altitude": 50, "view": "oblique",
              "gcps": [{"pixel": p.tolist(), "world": w.tolist()} for p, w in zip(cal.pixels, cal.world, strict=True)]}]}
    flight = parse_recipe(recipe, tmp_path).flights[0]
    n = 30
    xy = np.c_[np.linspace(-20, 10, n), np.full(n, 3.0)]
    boxes = cuboid_boxes(geo, xy, np.zeros(n), np.tile(VEHICLE_DIMS_M["car"], (n, 1)))
    tracked = TrackedBoxes(np.arange(n), np.ones(n, np.int64), boxes, boxes.copy(), np.ones(n))
    info = VideoInfo(path=Path("v.mp4"), width=SIZE[0], height=SIZE[1], fps=30.0, num_frames=n, codec="h264")
    transforms = [FrameTransform(i, np.eye(3), 100, 0.05) for i in range(n)]
    for camera, flagged in ((geo, False), (CameraGeometry(np.full((3, 3), np.nan), geo.R, geo.t), True)):
        inputs = track_kinematics(flight, tracked, cal, info, 0, transforms, camera)
        table = tracks_table(inputs, info.fps)
        assert len(table) == n and np.isfinite(table[["xCenter", "yCenter", "speed"]].to_numpy()).all()
        assert table["interpolated"].all() == flagged and table["bboxLeft"].notna().all()
