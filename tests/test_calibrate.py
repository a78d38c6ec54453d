"""GCP homography: exact with four points, least squares with more, honest residuals."""

from __future__ import annotations

import numpy as np
import pytest

from dtdata.errors import CalibrationError
from dtdata.geometry.calibrate import box_anchor, fit_homography, gcp_geometry_problems


def _true_h() -> np.ndarray:
    return np.array([[0.05, 0.002, -10.0], [0.001, -0.048, 20.0], [1e-6, 2e-6, 1.0]])


def _project(H: np.ndarray, px: np.ndarray) -> np.ndarray:
    p = np.c_[px, np.ones(len(px))] @ H.T
    return p[:, :2] / p[:, 2:]


def test_four_points_are_exact() -> None:
    px = np.array([[100, 80], [1800, 120], [1700, 1000], [150, 950.0]])
    cal = fit_homography(px, _project(_true_h(), px))
    assert cal.rmse_m < 1e-9
    q = np.array([[960, 540.0], [300, 300]])
    np.testing.assert_allclose(cal.to_ground(q), _project(_true_h(), q), atol=1e-9)


def test_least_squares_with_noisy_points_reports_residuals() -> None:
    rng = np.random.default_rng(0)
    px = rng.uniform([0, 0], [1920, 1080], size=(12, 2))
    world = _project(_true_h(), px) + rng.normal(0, 0.05, size=(12, 2))
    cal = fit_homography(px, world)
    assert 0.01 < cal.rmse_m < 0.1
    assert cal.residuals_m.shape == (12,)
    # Fit stays close to the truth away from the GCPs too.
    q = np.array([[960, 540.0]])
    assert np.linalg.norm(cal.to_ground(q) - _project(_true_h(), q)) < 0.1


def test_metres_per_pixel() -> None:
    px = np.array([[0, 0], [100, 0], [100, 100], [0, 100.0]])
    cal = fit_homography(px, px / 20.0)
    assert cal.metres_per_pixel((50, 50)) == pytest.approx(0.05)


@pytest.mark.parametrize(
    "pixels, message",
    [
        ([(0, 0), (1, 1), (2, 2), (3, 3), (4, 4)], "one line"),
        ([(0, 0), (10, 0), (20, 0), (5, 10)], "three of the four"),
        ([(0, 0), (10, 0), (10, 10), (0, 0)], "repeats"),
        ([(0, 0), (10, 0), (10, 10)], "at least 4"),
    ],
)
def test_unusable_gcps_are_refused(pixels: list, message: str) -> None:
    world = [(x * 0.1, y * 0.1) for x, y in pixels]
    assert any(message in m for _, m in gcp_geometry_problems(pixels, world))
    with pytest.raises(CalibrationError, match=message):
        fit_homography(pixels, world)


def test_box_anchor_by_view() -> None:
    boxes = np.array([[10, 20, 30, 60.0]])
    np.testing.assert_allclose(box_anchor(boxes, "auto", "top-down"), [[20, 40]])
    np.testing.assert_allclose(box_anchor(boxes, "auto", "oblique"), [[20, 60]])
    np.testing.assert_allclose(box_anchor(boxes, "center", "oblique"), [[20, 40]])


@pytest.mark.parametrize("n", [4, 8])
def test_utm_size_coordinates_lose_no_precision(n: int) -> None:
    # A world frame of UTM eastings and northings: the fit is made about the
    # GCPs' centroid, every method still speaks the user's frame.
    rng = np.random.default_rng(3)
    px = rng.uniform([50, 50], [1870, 1030], size=(n, 2))
    local = _project(_true_h(), px)
    offset = np.array([512_345.0, 5_432_100.0])
    cal = fit_homography(px, local + offset)
    assert cal.recentred and np.allclose(cal.origin, (local + offset).mean(axis=0))
    q = rng.uniform([0, 0], [1920, 1080], size=(200, 2))
    # As exact as the same fit in a local frame (OpenCV's least squares stops at a few micrometres;
    # fitted in UTM numbers it was off by centimetres).
    err = np.abs(cal.to_ground(q) - offset - _project(_true_h(), q)).max()
    err_local = np.abs(fit_homography(px, local).to_ground(q) - _project(_true_h(), q)).max()
    assert err < max(2 * err_local, 1e-8) and err < 1e-5
    np.testing.assert_allclose(cal.to_image(_project(_true_h(), q) + offset), q, atol=1e-3)
    assert cal.rmse_m < 1e-5
    # H itself maps to the user's frame, as written to calibration.json and the manifest.
    full = np.c_[q, np.ones(len(q))] @ cal.H.T
    np.testing.assert_allclose(full[:, :2] / full[:, 2:] - offset, _project(_true_h(), q), atol=1e-4)


def test_ordinary_coordinates_are_fitted_as_given() -> None:
    px = np.array([[100, 80], [1800, 120], [1700, 1000], [150, 950.0], [900, 500]])
    cal = fit_homography(px, _project(_true_h(), px) + [3000.0, -2000.0])
    assert not cal.recentred and cal.origin == (0.0, 0.0) and cal.local_H is cal.H


@pytest.mark.parametrize("bad", [float("nan"), float("inf")])
def test_a_gcp_that_is_not_finite_is_named(bad: float) -> None:
    px = [(0, 0), (100, 0), (100, 100), (0, 100), (50, 40)]
    world = [[x * 0.1, y * 0.1] for x, y in px]
    world[3][1] = bad
    with pytest.raises(CalibrationError, match=r"gcps\[3\]\.world: \[0\.0, (nan|inf)\] is not a pair of finite numbers"):
        fit_homography(px, world)
    assert gcp_geometry_problems(world, world)[0][0] == "[3].pixel"
