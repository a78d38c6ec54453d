"""Position uncertainty: the calibration term matches the true error of the fitted plane."""

from __future__ import annotations

import numpy as np

from dtdata.geometry.calibrate import fit_homography
from dtdata.geometry.uncertainty import calibration_std, homography_covariance, registration_std_px
from dtdata.synth.camera import Camera

CAM = Camera.from_pose((1920, 1080), (0.0, -40.0, 50.0), pitch=50.0)


def test_calibration_std_predicts_the_plane_error() -> None:
    rng = np.random.default_rng(0)
    predicted, actual = [], []
    for _ in range(60):
        px = rng.uniform([100, 350], [1820, 1000], size=(8, 2))
        cal = fit_homography(px, CAM.image_to_ground(px) + rng.normal(0, 0.3, (8, 2)))
        q = rng.uniform([100, 350], [1820, 1000], size=(50, 2))
        predicted.append(calibration_std(cal, homography_covariance(cal), q))
        actual.append(np.linalg.norm(cal.to_ground(q) - CAM.image_to_ground(q), axis=1))
    ratio = np.sqrt(np.mean(np.concatenate(actual) ** 2)) / np.sqrt(np.mean(np.concatenate(predicted) ** 2))
    assert 0.67 < ratio < 1.5, ratio


def test_uncertainty_grows_outside_the_gcps() -> None:
    rng = np.random.default_rng(1)
    px = rng.uniform([600, 500], [1300, 800], size=(8, 2))
    cal = fit_homography(px, CAM.image_to_ground(px) + rng.normal(0, 0.3, (8, 2)))
    std = calibration_std(cal, homography_covariance(cal), [[950, 650], [1850, 1050]])
    assert std[1] > 2 * std[0]


def test_four_gcps_leave_it_unknown_and_registration_term() -> None:
    px = np.array([[100, 350], [1800, 340], [1750, 1000], [150, 990.0]])
    cal = fit_homography(px, CAM.image_to_ground(px))
    assert homography_covariance(cal) is None
    assert np.isnan(calibration_std(cal, None, [[500, 500]])).all()
    np.testing.assert_allclose(registration_std_px(np.array([0.2, np.nan]), np.array([800, 0])), [0.02, 0.0])
