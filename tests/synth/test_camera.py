"""The pinhole camera: field of view, pose conventions, homography."""

from __future__ import annotations

import math

import numpy as np

from dtdata.synth import Camera
from dtdata.synth.camera import intrinsics


def test_diagonal_field_of_view_is_83_degrees() -> None:
    K = intrinsics((1280, 720))
    half_diag = math.hypot(640, 360)
    assert math.isclose(2 * math.degrees(math.atan(half_diag / K[0, 0])), 83.0)
    assert (K[0, 2], K[1, 2]) == (639.5, 359.5)


def test_top_down_camera_has_x_along_image_u_and_y_up() -> None:
    cam = Camera.from_pose((640, 360), (0.0, 0.0, 50.0), pitch=90.0)
    c, right, ahead = cam.project([[0, 0, 0], [10, 0, 0], [0, 10, 0]])
    assert np.allclose(c, [319.5, 179.5])
    assert right[0] > c[0] and math.isclose(right[1], c[1], abs_tol=1e-9)
    assert ahead[1] < c[1] and math.isclose(ahead[0], c[0], abs_tol=1e-9)


def test_homography_and_back_projection_agree_with_project() -> None:
    cam = Camera.from_pose((1280, 720), (1.0, -40.0, 50.0), pitch=50.0, yaw=2.0, roll=0.5)
    ground = np.array([[0.0, 0.0], [30.0, 10.0], [-25.0, -8.0], [5.0, 20.0]])
    px = cam.project(np.c_[ground, np.zeros(4)])
    h = np.c_[ground, np.ones(4)] @ cam.ground_to_image_homography().T
    assert np.allclose(h[:, :2] / h[:, 2:], px)
    assert np.allclose(cam.image_to_ground(px), ground)
    assert np.allclose(cam.center, [1.0, -40.0, 50.0])


def test_oblique_camera_sees_near_road_lower_in_the_image() -> None:
    cam = Camera.from_pose((640, 360), (0.0, -42.0, 50.0), pitch=50.0)
    near, far = cam.project([[0, -10, 0], [0, 10, 0]])
    assert near[1] > far[1]
