"""Position uncertainty of a ground point from calibration and registration.

Two sources are propagated to every tracks row (``positionStd``, metres, the
root of the summed variances of x and y):

* **calibration**: the GCP homography's parameter covariance, estimated by
  least squares from the GCP residuals (``s^2 (J^T J)^-1`` with ``s^2`` the
  residual variance over ``2N - 8`` degrees of freedom), carried to the
  row's reference pixel. It grows away from the GCPs and outside their
  hull. Four GCPs leave no degrees of freedom: the calibration term, and so
  ``positionStd``, is then unknown (null).
* **registration**: the frame's registration error in reference pixels,
  estimated as the median feature reprojection error divided by the square
  root of the inliers per homography parameter, times the local ground size
  of a pixel.

Detection and anchor errors are not part of it (see docs/benchmarks.md for
those).

Example:
    >>> import numpy as np
    >>> from dtdata.geometry.calibrate import fit_homography
    >>> rng = np.random.default_rng(0)
    >>> px = rng.uniform(0, 1000, (10, 2))
    >>> cal = fit_homography(px, px * [0.05, -0.05] + rng.normal(0, 0.2, (10, 2)))
    >>> cov = homography_covariance(cal)
    >>> float(calibration_std(cal, cov, [[500.0, 500.0]])[0]) < 0.2
    True
"""

from __future__ import annotations

import numpy as np

from dtdata.geometry.calibrate import Calibration

__all__ = ["calibration_std", "homography_covariance", "registration_std_px"]


def _apply(h8: np.ndarray, px: np.ndarray) -> np.ndarray:
    """Ground points (..., N, 2) of pixels (N, 2) for parameter vectors h8 (..., 8), h33 = 1."""
    H = np.concatenate([h8, np.ones(h8.shape[:-1] + (1,))], axis=-1).reshape(h8.shape[:-1] + (3, 3))
    p = np.c_[px, np.ones(len(px))]
    q = np.einsum("...ij,nj->...ni", H, p)
    return q[..., :2] / q[..., 2:3]


def _jacobian(h8: np.ndarray, px: np.ndarray) -> np.ndarray:
    """d(ground)/d(h) at each pixel: (N, 2, 8), by central differences."""
    eps = 1e-7 * np.maximum(np.abs(h8), 1e-3)
    plus = h8 + np.diag(eps)
    minus = h8 - np.diag(eps)
    d = (_apply(plus, px) - _apply(minus, px)) / (2 * eps)[:, None, None]  # (8, N, 2)
    return np.transpose(d, (1, 2, 0))


def homography_covariance(cal: Calibration) -> np.ndarray | None:
    """Covariance (8 x 8) of the homography parameters, or None with four GCPs."""
    px = cal.undistort(cal.pixels)
    n = len(px)
    if n < 5:
        return None
    # In the fit's own frame: with UTM-size coordinates the user-frame
    # parameters would make J^T J numerically singular.
    H = cal.local_H / cal.local_H[2, 2]
    h8 = H.ravel()[:8]
    J = _jacobian(h8, px).reshape(2 * n, 8)
    r = (_apply(h8, px) - cal.local_world).ravel()
    s2 = float(r @ r) / (2 * n - 8)
    try:
        return s2 * np.linalg.inv(J.T @ J)
    except np.linalg.LinAlgError:
        return None


def calibration_std(
    cal: Calibration, cov: np.ndarray | None, points_px: np.ndarray | list
) -> np.ndarray:
    """Calibration part of the position uncertainty (m) at reference pixels (N, 2); NaN when unknown."""
    pts = np.asarray(points_px, float).reshape(-1, 2)
    if cov is None or len(pts) == 0:
        return np.full(len(pts), np.nan)
    H = cal.local_H / cal.local_H[2, 2]
    J = _jacobian(H.ravel()[:8], cal.undistort(pts))  # (N, 2, 8)
    var = np.einsum("nik,kl,nil->n", J, cov, J)
    return np.sqrt(np.maximum(var, 0.0))


def registration_std_px(error_px: np.ndarray, inliers: np.ndarray) -> np.ndarray:
    """Registration error of a frame in reference pixels, from its feature residuals.

    The homography averages ``inliers`` matches into 8 parameters, so its
    error is about the median feature error over ``sqrt(inliers / 8)``.
    Frames without a measured error (stabilisation off) count as exact.
    """
    e = np.nan_to_num(np.asarray(error_px, float), nan=0.0)
    n = np.maximum(np.asarray(inliers, float), 8.0)
    return e / np.sqrt(n / 8.0)
