"""The truth agrees with the camera, the GCPs, the physics and the pixels."""

from __future__ import annotations

import cv2
import numpy as np
import pandas as pd

from dtdata.synth import SynthResult

from .conftest import decode


def test_reference_pixels_are_the_reference_camera_projection(
    topdown: SynthResult, topdown_truth: pd.DataFrame
) -> None:
    t = topdown_truth
    px = topdown.camera.project(np.c_[t["xCenter"], t["yCenter"], np.zeros(len(t))])
    assert np.allclose(px, t[["uRef", "vRef"]].to_numpy(), atol=1e-9)


def test_gcps_are_exact_and_their_homography_maps_truth_to_1_mm(
    topdown: SynthResult, topdown_truth: pd.DataFrame
) -> None:
    px = np.array([p for p, _ in topdown.gcps])
    world = np.array([w for _, w in topdown.gcps])
    assert np.allclose(topdown.camera.project(np.c_[world, np.zeros(len(world))]), px, atol=0.0051)
    # Spread: points from more than two marking lines and along the road.
    assert len(np.unique(world[:, 1])) >= 3 and np.ptp(px[:, 0]) > 0.5 * topdown.resolution[0]
    H, _ = cv2.findHomography(px, world, 0)
    ref = topdown_truth[["uRef", "vRef"]].to_numpy()
    inside = (ref[:, 0] > 0) & (ref[:, 0] < 640) & (ref[:, 1] > 0) & (ref[:, 1] < 360)
    mapped = cv2.perspectiveTransform(ref[inside][None], H)[0]
    err = np.hypot(*(mapped - topdown_truth[["xCenter", "yCenter"]].to_numpy()[inside]).T)
    assert err.max() < 1e-3


def test_speed_and_heading_follow_the_velocity(topdown_truth: pd.DataFrame) -> None:
    t = topdown_truth
    assert np.allclose(t["speed"], np.hypot(t["xVelocity"], t["yVelocity"]))
    kmh = t["speed"] * 3.6
    assert kmh.min() >= 40 and kmh.max() <= 130
    heading = np.radians(t["heading"])
    assert np.allclose(np.cos(heading) * t["speed"], t["xVelocity"])
    assert np.allclose(np.sin(heading) * t["speed"], t["yVelocity"])
    assert ((t["heading"] > -180) & (t["heading"] <= 180)).all()


def test_positions_integrate_the_velocities(topdown_truth: pd.DataFrame) -> None:
    t = topdown_truth.sort_values(["trackId", "frame"])
    same = (t["trackId"].diff() == 0) & (t["frame"].diff() == 1)
    mean_vx = 0.5 * (t["xVelocity"] + t["xVelocity"].shift())
    dx = t["xCenter"].diff()
    assert np.allclose(dx[same], (mean_vx / 30.0)[same], atol=1e-3)


def test_traffic_flows_both_ways_in_its_own_lanes(topdown_truth: pd.DataFrame) -> None:
    t = topdown_truth
    plus = t["xVelocity"] > 0
    assert plus.any() and (~plus).any()
    assert (t.loc[plus, "yCenter"] < 0).all() and (t.loc[~plus, "yCenter"] > 0).all()
    assert (t.loc[plus, "laneIndex"] <= 3).all() and (t.loc[~plus, "laneIndex"] >= 4).all()


def test_no_two_vehicles_in_a_lane_overlap(
    topdown_truth: pd.DataFrame, oblique: SynthResult
) -> None:
    for t in (topdown_truth, pd.read_parquet(oblique.truth)):
        t = t.sort_values(["frame", "laneIndex", "xCenter"])
        same = (t["frame"].diff() == 0) & (t["laneIndex"].diff() == 0)
        gap = t["xCenter"].diff() - 0.5 * (t["length"] + t["length"].shift())
        assert (gap[same] > 0).all()


def test_vehicles_enter_and_leave_across_the_image_border(topdown_truth: pd.DataFrame) -> None:
    t = topdown_truth
    last = t["frame"].max()
    for _, track in t.groupby("trackId"):
        first, final = track.iloc[0], track.iloc[-1]
        if first["frame"] > 0:
            assert first["visibility"] < 1.0
        if final["frame"] < last:
            assert final["visibility"] < 1.0


def test_vehicles_are_in_the_video_where_the_truth_says(still: SynthResult) -> None:
    frames = np.array(decode(still.video)).astype(np.int16)
    background = np.median(frames, axis=0)
    t = pd.read_parquet(still.truth)
    contrast, checked = [], 0
    for k in range(0, len(frames), 10):
        rows = t[t["frame"] == k]
        covered = np.zeros(frames.shape[1:3], bool)
        for r in rows.itertuples():
            x0, y0 = int(np.floor(r.bboxLeft)), int(np.floor(r.bboxTop))
            x1, y1 = int(np.ceil(r.bboxLeft + r.bboxWidth)), int(np.ceil(r.bboxTop + r.bboxHeight))
            covered[max(y0 - 2, 0) : y1 + 3, max(x0 - 2, 0) : x1 + 3] = True
            if r.visibility == 1.0 and r.bboxWidth * r.bboxHeight >= 60:
                diff = np.abs(
                    frames[k, y0 : y1 + 1, x0 : x1 + 1] - background[y0 : y1 + 1, x0 : x1 + 1]
                )
                contrast.append(diff.mean())
        # Away from every truth box the frame is the empty road: no vehicle is missing.
        rest = np.abs(frames[k] - background)[~covered]
        assert rest.mean() < 3.0
        checked += 1
    assert checked >= 5 and len(contrast) >= 10
    assert np.mean(np.array(contrast) > 12.0) >= 0.95


def test_oblique_vehicles_near_the_camera_look_bigger(oblique: SynthResult) -> None:
    t = pd.read_parquet(oblique.truth)
    cars = t[(t["class"] == "car") & (t["visibility"] == 1.0)]
    area = cars["bboxWidth"] * cars["bboxHeight"] / (cars["length"] * cars["width"])
    # The outer lane nearest the camera (y < 0) against the outer lane farthest from it.
    near, far = area[cars["laneIndex"] == 1], area[cars["laneIndex"] == 6]
    assert len(near) > 20 and len(far) > 20
    assert near.median() > 1.2 * far.median()
    assert np.all(np.diff(oblique.camera.project([[0, -15, 0], [0, 0, 0], [0, 15, 0]])[:, 1]) < 0)
