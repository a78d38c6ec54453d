"""A curved road: exact geometry, truth in world metres, paint along the curve, GCPs, builds."""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner

from dtdata.cli import main
from dtdata.synth import SynthResult, SynthSpec, render_flight
from dtdata.synth.road import DASH_GAP, DASH_LENGTH, LANE_WIDTH, RoadLayout
from dtdata.synth.scenery import create_scenery
from dtdata.synth.shape import RoadShape, true_lanes
from dtdata.synth.traffic import TrafficState

from .conftest import decode

RADIUS = 120.0


@pytest.fixture(scope="module")
def curved(tmp_path_factory: pytest.TempPathFactory) -> SynthResult:
    """A 2 s top-down flight at 40 m over a road curving on a 120 m circle."""
    spec = SynthSpec(
        seconds=2.0, resolution=(640, 360), altitude=40.0, road="curved", radius=RADIUS, seed=4
    )
    return render_flight(spec, tmp_path_factory.mktemp("curved"))


@pytest.fixture(scope="module")
def first_frame(curved: SynthResult) -> np.ndarray:
    """The curved flight's first frame as decoded from its video, BGR float."""
    return decode(curved.video)[0].astype(np.float64)


@pytest.fixture(scope="module")
def curved_truth(curved: SynthResult) -> pd.DataFrame:
    return pd.read_parquet(curved.truth).sort_values(["trackId", "frame"]).reset_index(drop=True)


# ------------------------------------------------------------------ geometry


@pytest.mark.parametrize("radius", [100.0, 750.0, 3000.0])
def test_road_and_world_coordinates_are_inverse(radius: float) -> None:
    shape = RoadShape(radius)
    rng = np.random.default_rng(0)
    s = rng.uniform(-0.999 * math.pi * radius, 0.999 * math.pi * radius, 500)
    n = rng.uniform(-20.0, 20.0, 500)
    x, y = shape.to_world(s, n)
    s2, n2 = shape.to_road(x, y)
    assert np.allclose(s2, s, atol=1e-9 * radius) and np.allclose(n2, n, atol=1e-9)
    # Offset n is the distance from the centre line, to the left of the direction of +s.
    assert np.allclose(np.hypot(x, radius - y), radius - n)
    assert shape.to_world(0.0, -3.0) == (0.0, -3.0)


def test_velocity_and_acceleration_are_the_derivatives_of_the_world_point() -> None:
    """A point moving in (s, n): the chain rule, with centripetal and Coriolis terms,
    matches central differences of its world position."""
    shape = RoadShape(150.0)
    rng = np.random.default_rng(1)
    s0, v, acc = rng.uniform(-300, 300, 50), rng.uniform(-35, 35, 50), rng.uniform(-3, 3, 50)
    n0, dn, ddn = rng.uniform(-15, 15, 50), rng.uniform(-1.5, 1.5, 50), rng.uniform(-1, 1, 50)

    def world(t: float) -> np.ndarray:
        s, n = s0 + v * t + 0.5 * acc * t * t, n0 + dn * t + 0.5 * ddn * t * t
        return np.stack(shape.to_world(s, n))

    h = 1e-3
    fd_v = (world(h) - world(-h)) / (2 * h)
    fd_a = (world(h) - 2 * world(0.0) + world(-h)) / (h * h)
    assert np.allclose(np.stack(shape.velocity(s0, n0, v, dn)), fd_v, atol=1e-5)
    assert np.allclose(np.stack(shape.acceleration(s0, n0, v, dn, acc, ddn)), fd_a, atol=1e-3)
    # Driving round at constant speed on a circle of radius 155 m: v^2 / rho towards the centre.
    vx, _ = shape.velocity(0.0, -5.0, 30.0, 0.0)
    ax, ay = shape.acceleration(0.0, -5.0, 30.0, 0.0, 0.0, 0.0)
    assert np.isclose(vx, 31.0) and np.allclose([ax, ay], [0.0, 31.0**2 / 155.0])


def test_a_standing_vehicle_faces_along_its_lane() -> None:
    shape = RoadShape(200.0)
    s = np.array([100.0 * math.pi, 100.0 * math.pi])  # a quarter round: the road heads +y
    zeros = np.zeros(2)
    state = TrafficState(
        time=0.0, uid=np.array([1, 2]), cls=np.array([0, 0]), x=s, y=np.array([-5.0, 5.0]),
        vx=np.array([0.0, -0.0]), vy=zeros, ax=zeros, ay=zeros, heading=zeros,
        length=np.full(2, 4.5), width=np.full(2, 1.8), height=np.full(2, 1.5),
        local_points=np.zeros((2, 16, 3)), colours=np.zeros((2, 4, 3)),
    )  # fmt: skip
    world = shape.world_state(state)
    assert np.allclose(world.heading, [math.pi / 2, -math.pi / 2])
    assert np.allclose([world.x[0], world.y[0]], [205.0, 200.0])


def test_true_lanes_are_world_polylines_in_the_driving_direction() -> None:
    lanes = true_lanes(3, (-40.0, 40.0), radius=RADIUS)
    road = RoadLayout(3, (0.0, 0.0), (0.0, 0.0))
    shape = RoadShape(RADIUS)
    assert [ln.lane_index for ln in lanes] == [1, 2, 3, 4, 5, 6]
    assert [ln.direction for ln in lanes] == [1, 1, 1, -1, -1, -1]
    for ln in lanes:
        assert ln.width == LANE_WIDTH and ln.centre_line.shape == (41, 2)
        s, n = shape.to_road(*ln.centre_line.T)
        assert np.allclose(np.diff(s), 2.0 * ln.direction)  # every 2 m, in the driving direction
        assert np.all(road.lane_index(n) == ln.lane_index)
        assert np.allclose(np.abs(n - n.mean()), 0.0, atol=1e-9)
    straight = true_lanes(2, (0.0, 10.0))
    assert np.allclose(straight[0].centre_line, np.c_[np.arange(0.0, 11.0, 2.0), np.full(6, -6.75)])
    assert np.allclose(straight[3].centre_line[0], [10.0, 6.75])


def test_scenery_keeps_off_the_curved_road() -> None:
    shape = RoadShape(100.0)
    keep_out = 20.0
    scenery = create_scenery(
        np.random.default_rng(2), (-150.0, 150.0, -100.0, 250.0), keep_out, shape.rect_clear
    )
    assert len(scenery.patches) > 20 and len(scenery.trees) > 100
    for p in scenery.patches:
        assert shape.rect_clear(p.x0, p.x1, p.y0, p.y1, keep_out)
    for t in scenery.trees:
        corners = np.array([[t.x - t.radius, t.y - t.radius], [t.x + t.radius, t.y + t.radius]])
        assert shape.rect_clear(*corners[:, 0], *corners[:, 1], keep_out)
        _, n = shape.to_road(t.x, t.y)
        assert abs(n) > keep_out
    # Something on the road, something inside the ring.
    assert not shape.rect_clear(-1.0, 1.0, -1.0, 1.0, keep_out)
    assert shape.rect_clear(-5.0, 5.0, 95.0, 105.0, keep_out)


# --------------------------------------------------------------------- truth


def test_truth_velocities_and_accelerations_are_the_derivatives_of_the_positions(
    curved_truth: pd.DataFrame,
) -> None:
    t = curved_truth
    same = ((t["trackId"].diff() == 0) & (t["frame"].diff() == 1)).to_numpy()
    assert same.sum() > 150
    for pos, vel, acc in (
        ("xCenter", "xVelocity", "xAcceleration"),
        ("yCenter", "yVelocity", "yAcceleration"),
    ):
        mean_v = 0.5 * (t[vel] + t[vel].shift())
        assert np.allclose(t[pos].diff()[same], (mean_v / 30.0)[same], atol=1e-4)
        mean_a = 0.5 * (t[acc] + t[acc].shift())
        assert np.allclose((t[vel].diff() * 30.0)[same], mean_a[same], atol=0.01)
    # Driving round the curve takes about v^2 / R of acceleration towards its centre.
    assert (
        np.hypot(t["xAcceleration"], t["yAcceleration"]).median()
        > 0.7 * (t["speed"] ** 2 / RADIUS).median()
    )


def test_headings_follow_the_velocity_and_the_road(curved_truth: pd.DataFrame) -> None:
    t = curved_truth
    heading = np.radians(t["heading"])
    assert np.allclose(np.cos(heading) * t["speed"], t["xVelocity"])
    assert np.allclose(np.sin(heading) * t["speed"], t["yVelocity"])
    # Along the road: the tangent at the vehicle's s, turned round for traffic towards -s.
    s, _ = RoadShape(RADIUS).to_road(t["xCenter"], t["yCenter"])
    tangent = s / RADIUS + np.where(t["laneIndex"] > 3, math.pi, 0.0)
    off = np.degrees(np.abs(np.angle(np.exp(1j * (heading - tangent)))))
    assert (
        off.max() < 5.0 and np.ptp(s / RADIUS) > 0.3
    )  # the view spans more than 17 degrees of the curve


def test_every_vehicle_is_in_the_lane_its_lane_index_names(
    curved: SynthResult, curved_truth: pd.DataFrame
) -> None:
    t = curved_truth
    s, n = curved.shape.to_road(t["xCenter"], t["yCenter"])
    lane = t["laneIndex"].to_numpy()
    assert set(lane) >= {1, 2, 4, 5}
    assert np.array_equal(curved.road.lane_index(n), lane)
    # Against the true lanes' world polylines: within half a lane of its centre line.
    lanes = {
        ln.lane_index: ln
        for ln in true_lanes(3, (s.min() - 2.0, s.max() + 2.0), radius=RADIUS, step=0.5)
    }
    for k in np.unique(lane):
        line = lanes[k].centre_line
        pts = t.loc[lane == k, ["xCenter", "yCenter"]].to_numpy()
        dist = np.min(np.linalg.norm(pts[:, None, :] - line[None, :, :], axis=2), axis=1)
        assert dist.max() < LANE_WIDTH / 2
    # World y alone would put vehicles in the wrong lanes where the road has curved away.
    assert np.mean(curved.road.lane_index(t["yCenter"].to_numpy()) != lane) > 0.1


def test_truth_metadata_names_the_curve(curved: SynthResult) -> None:
    meta = pq.read_schema(curved.truth).metadata
    road = json.loads(meta[b"dtdata.synth.road"])
    assert (
        road["shape"] == "curved"
        and road["radius_m"] == RADIUS
        and road["lanes_per_direction"] == 3
    )
    spec = json.loads(meta[b"dtdata.synth.spec"])
    assert spec["road"] == "curved" and spec["radius"] == RADIUS


# ------------------------------------------------------------------- picture


def _pixels(
    res: SynthResult,
    frame: np.ndarray,
    s: np.ndarray,
    n: np.ndarray,
    covered: np.ndarray,
    shape: RoadShape | None = None,
) -> np.ndarray:
    """BGR of ``frame`` at road points (NaN: outside, or on a vehicle).

    ``shape`` maps them to the world; default: the flight's own road.
    """
    x, y = (shape or res.shape).to_world(s, n)
    px = np.rint(res.camera.project(np.c_[x, y, np.zeros_like(x)])).astype(int)
    w, h = res.resolution
    ok = (px[:, 0] >= 2) & (px[:, 0] < w - 2) & (px[:, 1] >= 2) & (px[:, 1] < h - 2)
    ok[ok] &= ~covered[px[ok, 1], px[ok, 0]]
    out = np.full((len(s), 3), np.nan)
    out[ok] = frame[px[ok, 1], px[ok, 0]]
    return out


def _vehicle_mask(res: SynthResult, truth: pd.DataFrame) -> np.ndarray:
    w, h = res.resolution
    covered = np.zeros((h, w), bool)
    for r in truth[truth["frame"] == 0].itertuples():
        covered[max(int(r.bboxTop) - 2, 0) : int(r.bboxTop + r.bboxHeight) + 3,
                max(int(r.bboxLeft) - 2, 0) : int(r.bboxLeft + r.bboxWidth) + 3] = True  # fmt: skip
    return covered


def test_the_first_frame_shows_dashes_along_the_curve(
    curved: SynthResult, curved_truth: pd.DataFrame, first_frame: np.ndarray
) -> None:
    covered = _vehicle_mask(curved, curved_truth)
    paint, asphalt, gaps, straight = [], [], [], []
    for line in curved.road.marking_lines():
        if line.dash_phase is None:
            continue
        middle = line.dash_phase + np.arange(-10, 10) * (DASH_LENGTH + DASH_GAP) + DASH_LENGTH / 2
        n = np.full(middle.size, line.y)
        paint.append(_pixels(curved, first_frame, middle, n, covered))
        gaps.append(
            _pixels(curved, first_frame, middle + DASH_LENGTH / 2 + DASH_GAP / 2, n, covered)
        )
        asphalt.append(
            _pixels(curved, first_frame, middle, n - np.sign(line.y) * LANE_WIDTH / 2, covered)
        )
        # Where the dash would be on a straight road (x = s, y = n), away from the origin.
        far = np.abs(middle) > 15.0
        straight.append(_pixels(curved, first_frame, middle[far], n[far], covered, RoadShape()))
    paint_v, asphalt_v, gap_v, straight_v = (
        np.concatenate(v).mean(axis=1) for v in (paint, asphalt, gaps, straight)
    )
    seen = ~np.isnan(paint_v)
    assert seen.sum() >= 8
    assert np.nanmedian(paint_v) > np.nanmedian(asphalt_v) + 80
    assert np.mean(paint_v[seen] > np.nanmax(asphalt_v) + 20) >= 0.9
    assert np.nanmedian(gap_v) < np.nanmedian(asphalt_v) + 20
    assert (
        np.sum(~np.isnan(straight_v)) >= 4 and np.nanmedian(straight_v) < np.nanmedian(paint_v) - 60
    )


def test_the_curve_is_paved_wherever_it_is_in_view(
    curved: SynthResult, curved_truth: pd.DataFrame, first_frame: np.ndarray
) -> None:
    """Lane centres and shoulders are grey asphalt all along the curve, and the verge beyond is not."""
    covered = _vehicle_mask(curved, curved_truth)
    road = curved.road
    s = np.arange(-60.0, 60.0, 1.0)
    centres = [road.lane_center(d, k) for d in (1, -1) for k in range(3)]
    shoulders = [sign * (road.lanes_half_width + 1.2) for sign in (-1.0, 1.0)]
    bgr = np.concatenate(
        [
            _pixels(curved, first_frame, s, np.full(s.size, n0), covered)
            for n0 in centres + shoulders
        ]
    )
    bgr = bgr[~np.isnan(bgr[:, 0])]
    assert len(bgr) > 300
    grey = np.ptp(bgr, axis=1)
    assert np.all(grey < 20) and np.all(np.abs(bgr.mean(axis=1) - 92) < 35)
    verge = np.concatenate(
        [
            _pixels(
                curved,
                first_frame,
                s,
                np.full(s.size, sign * (road.paved_half_width + 1.0)),
                covered,
            )
            for sign in (-1, 1)
        ]
    )
    verge = verge[~np.isnan(verge[:, 0])]
    assert len(verge) > 50 and np.median(verge[:, 1] - verge[:, 0]) > 20  # green grass, not grey


def test_gcps_lie_on_marking_corners_and_reproject_to_their_pixels(
    curved: SynthResult, curved_truth: pd.DataFrame
) -> None:
    import cv2

    px = np.array([p for p, _ in curved.gcps])
    world = np.array([w for _, w in curved.gcps])
    assert len(world) >= 6 and np.all(np.round(world, 3) == world)
    assert np.allclose(curved.camera.project(np.c_[world, np.zeros(len(world))]), px, atol=0.0051)
    # Each is a corner of a marking on the curve, to the 1 mm rounding.
    s, n = curved.shape.to_road(*world.T)
    edges = sorted(
        {
            round(ln.y + sign * ln.width / 2, 3)
            for ln in curved.road.marking_lines()
            for sign in (-1, 1)
        }
    )
    assert np.all(np.min(np.abs(n[:, None] - np.array(edges)[None, :]), axis=1) < 1.5e-3)
    assert len(np.unique(np.round(n, 2))) >= 3
    # The plane through them maps the truth's reference pixels to its world points.
    H, _ = cv2.findHomography(px, world, 0)
    t = curved_truth
    ref = t[["uRef", "vRef"]].to_numpy()
    inside = (ref[:, 0] > 0) & (ref[:, 0] < 640) & (ref[:, 1] > 0) & (ref[:, 1] < 360)
    mapped = cv2.perspectiveTransform(ref[inside][None], H)[0]
    assert np.hypot(*(mapped - t[["xCenter", "yCenter"]].to_numpy()[inside]).T).max() < 2e-3


# ------------------------------------------------------------- straight road

#: Digest of the truth of the straight flight below (values rounded to 1e-6), which the
#: curved road leaves unchanged (same spec hash, same vehicles).
STRAIGHT_TRUTH_DIGEST = "982bac404e96792d6a1100ff52c386ea90e7a7afbb280d52fdc1c4a82ed2a122"


def _truth_digest(path: Path) -> str:
    t = pd.read_parquet(path)
    num = t.drop(columns=["class"]).to_numpy(np.float64)
    return hashlib.sha256(np.round(num, 6).tobytes() + "|".join(t["class"]).encode()).hexdigest()


def test_a_straight_road_keeps_its_spec_and_truth(tmp_path: Path) -> None:
    spec = SynthSpec(seconds=1.0, resolution=(320, 180), seed=3, noise=0.0)
    assert SynthSpec(seconds=1.0, resolution=(320, 180), seed=3, noise=0.0, road="straight") == spec
    assert spec.to_dict() == {
        "altitude": 50.0, "view": "top-down", "pitch": None, "seconds": 1.0, "fps": 30.0,
        "resolution": [320, 180], "density": "moderate", "lanes_per_direction": 3, "seed": 3,
        "jitter": 1.0, "noise": 0.0, "gcp_noise_px": 0.0, "crf": 18,
    }  # fmt: skip
    assert spec.default_dataset_name() == "synth-50m-top-down-moderate-s3"
    res = render_flight(spec, tmp_path / "f")
    assert _truth_digest(res.truth) == STRAIGHT_TRUTH_DIGEST
    road = json.loads(pq.read_schema(res.truth).metadata[b"dtdata.synth.road"])
    assert "shape" not in road and "radius_m" not in road
    assert res.shape.straight


# -------------------------------------------------------------------- errors


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"road": "curved"}, r"SynthSpec\.radius must be given for a curved road"),
        ({"radius": 500.0}, r"SynthSpec\.radius must be None for a straight road"),
        ({"road": "straight", "radius": 500.0}, r"SynthSpec\.radius must be None"),
        (
            {"road": "curved", "radius": 99.0},
            r"SynthSpec\.radius must be a number in \[100, 3000\]",
        ),
        (
            {"road": "curved", "radius": 3001},
            r"SynthSpec\.radius must be a number in \[100, 3000\]",
        ),
        ({"road": "curved", "radius": float("nan")}, r"SynthSpec\.radius must"),
        ({"road": "curved", "radius": "500"}, r"SynthSpec\.radius must"),
        ({"road": "bent", "radius": 500.0}, r"SynthSpec\.road must be one of 'straight', 'curved'"),
    ],
)
def test_bad_road_and_radius_are_refused_naming_the_field(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        SynthSpec(**kwargs)


def test_a_curved_spec_keeps_road_and_radius() -> None:
    spec = SynthSpec(road="curved", radius=500)
    assert spec.radius == 500.0 and isinstance(spec.radius, float)
    d = spec.to_dict()
    assert (d["road"], d["radius"]) == ("curved", 500.0)
    assert spec.default_dataset_name() == "synth-50m-top-down-moderate-r500-s0"


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (
            ["--road", "curved"],
            "Error: --radius: required with --road curved: the radius in metres, 100 to 3000",
        ),
        (
            ["--radius", "500"],
            "Error: --radius: only with --road curved, got --radius 500 for a straight road",
        ),
        (
            ["--road", "curved", "--radius", "50"],
            "Error: --radius: expected metres from 100 to 3000, got 50",
        ),
    ],
)
def test_cli_names_the_option_in_one_line(tmp_path: Path, args: list[str], message: str) -> None:
    res = CliRunner().invoke(main, ["synth", *args, "--out", str(tmp_path / "s")])
    assert res.exit_code == 2
    assert res.output.splitlines() == [message]
    assert not (tmp_path / "s").exists()
    bad = CliRunner().invoke(main, ["synth", "--road", "bent", "--out", str(tmp_path / "s")])
    assert bad.exit_code == 2 and "'--road'" in bad.output


# --------------------------------------------------------------------- build


def test_dtdata_build_of_a_curved_flight_follows_the_curve(tmp_path: Path) -> None:
    from dtdata.evaluate import evaluate_kinematics, match_rows

    out = tmp_path / "flight"
    args = ["synth", "--seconds", "3", "--fps", "10", "--resolution", "320x180", "--seed", "3"]
    res = CliRunner().invoke(
        main, ["-q", *args, "--road", "curved", "--radius", "100", "--out", str(out)]
    )
    assert res.exit_code == 0, res.output
    res = CliRunner().invoke(
        main, ["-q", "build", str(out / "recipe.yaml"), "--out", str(tmp_path / "build"), "-j", "1"]
    )
    assert res.exit_code == 0, res.output
    recording = tmp_path / "build" / "synth"
    m = evaluate_kinematics(recording, out / "truth.parquet")
    assert m["foundVehicles"] >= 3 and m["positionErrorMedianM"] < 0.5
    # Matched rows sit in the true vehicle's lane across the road's curved stretch.
    tracks = pd.read_parquet(recording / "tracks.parquet")
    truth = pd.read_parquet(out / "truth.parquet")
    pairs = match_rows(tracks, truth, 2.0)
    pred = tracks.loc[pairs["pred_index"]]
    shape, road = RoadShape(100.0), RoadLayout(3, (0.0, 0.0), (0.0, 0.0))
    s, n = shape.to_road(pred["xCenter"], pred["yCenter"])
    true_lane = truth.loc[pairs["truth_index"], "laneIndex"].to_numpy()
    assert np.abs(s).max() > 20.0  # where the road is 2 m off its tangent
    assert np.mean(road.lane_index(n) == true_lane) > 0.9
