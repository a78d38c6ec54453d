"""Constant-velocity Kalman filters of many boxes at once.

Every track's state is ``cx, cy, w, h`` (box centre and size, reference
pixels) and their rates per frame. The motion model (``F``, ``H``) is that
of a filterpy ``KalmanFilter`` built by :func:`box_filter`; :class:`KalmanBank`
runs filterpy's predict and update equations (update in Joseph form, as
filterpy does) for all tracks of a frame in one batch of numpy operations,
because a Python loop over per-track filters dominates the tracker's time
at a few hundred vehicles per frame. The process and measurement noise scale
with the box size (larger boxes move and jitter more pixels), so each track
has its own ``Q`` and ``R``; :func:`noise` gives them.

Example:
    >>> import numpy as np
    >>> bank = KalmanBank()
    >>> bank.add(np.array([[10, 10, 30, 20.0]]))
    >>> bank.predict()
    >>> bank.boxes().round(1).tolist()
    [[10.0, 10.0, 30.0, 20.0]]
"""

from __future__ import annotations

import numpy as np
from filterpy.kalman import KalmanFilter

__all__ = ["KalmanBank", "box_filter", "noise", "to_z", "to_boxes"]

# Standard deviations as a share of the box's larger side (ByteTrack's
# choice, here on the larger side because aerial boxes turn with the road).
_STD_POS = 1.0 / 20.0
_STD_VEL = 1.0 / 160.0
_MIN_SIDE = 4.0  # px; keeps the noise of tiny boxes from vanishing


def to_z(boxes: np.ndarray) -> np.ndarray:
    """Boxes ``x1, y1, x2, y2`` (N, 4) -> measurements ``cx, cy, w, h`` (N, 4)."""
    b = np.asarray(boxes, np.float64).reshape(-1, 4)
    wh = b[:, 2:] - b[:, :2]
    return np.concatenate([b[:, :2] + wh / 2, wh], axis=1)


def to_boxes(z: np.ndarray) -> np.ndarray:
    """States or measurements starting ``cx, cy, w, h`` (N, >=4) -> boxes (N, 4)."""
    z = np.asarray(z, np.float64)
    z = z.reshape(len(z), -1) if z.size else np.zeros((0, 4))
    wh = np.maximum(z[:, 2:4], 1.0)
    return np.concatenate([z[:, :2] - wh / 2, z[:, :2] + wh / 2], axis=1)


def box_filter(box: np.ndarray) -> KalmanFilter:
    """A filterpy filter of one box: the model that :class:`KalmanBank` batches."""
    kf = KalmanFilter(dim_x=8, dim_z=4)
    kf.F = np.eye(8)
    kf.F[:4, 4:] = np.eye(4)
    kf.H = np.eye(4, 8)
    z = to_z(box)[0]
    kf.x[:4, 0] = z
    kf.P = np.diag(_initial_var(z[None])[0])
    return kf


def _side(z: np.ndarray) -> np.ndarray:
    return np.maximum(np.maximum(z[:, 2], z[:, 3]), _MIN_SIDE)


def _initial_var(z: np.ndarray) -> np.ndarray:
    s = _side(z)[:, None]
    return np.concatenate([(2 * _STD_POS * s) ** 2 * np.ones((1, 4)), (10 * _STD_VEL * s) ** 2 * np.ones((1, 4))], 1)


def noise(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-track ``(Q diagonal (N, 8), R diagonal (N, 4))`` from states (N, 8)."""
    s = _side(x)[:, None]
    q = np.concatenate([(_STD_POS * s) ** 2 * np.ones((1, 4)), (_STD_VEL * s) ** 2 * np.ones((1, 4))], 1)
    r = (_STD_POS * s) ** 2 * np.ones((1, 4))
    return q, r


class KalmanBank:
    """The Kalman filters of all live tracks, stored as arrays.

    Attributes:
        x: (N, 8) states ``cx, cy, w, h, vx, vy, vw, vh`` (pixels, pixels per frame).
        P: (N, 8, 8) state covariances.
    """

    def __init__(self) -> None:
        template = box_filter(np.array([0.0, 0.0, 1.0, 1.0]))
        self.F = template.F.copy()
        self.H = template.H.copy()
        self.x = np.zeros((0, 8))
        self.P = np.zeros((0, 8, 8))
        # State and covariance right after each filter's last update (OC-SORT re-update).
        self.saved_x = np.zeros((0, 8))
        self.saved_P = np.zeros((0, 8, 8))

    def __len__(self) -> int:
        return len(self.x)

    def add(self, boxes: np.ndarray) -> None:
        """Start filters at boxes (N, 4), with zero velocity."""
        z = to_z(boxes)
        x = np.concatenate([z, np.zeros_like(z)], axis=1)
        P = np.zeros((len(z), 8, 8))
        idx = np.arange(8)
        P[:, idx, idx] = _initial_var(z)
        self.x = np.concatenate([self.x, x])
        self.P = np.concatenate([self.P, P])
        self.saved_x = np.concatenate([self.saved_x, x])
        self.saved_P = np.concatenate([self.saved_P, P])

    def keep(self, mask: np.ndarray) -> None:
        """Drop the filters where ``mask`` is False."""
        self.x, self.P = self.x[mask], self.P[mask]
        self.saved_x, self.saved_P = self.saved_x[mask], self.saved_P[mask]

    def predict(self) -> None:
        """One frame ahead for every filter (filterpy ``predict`` with each track's Q)."""
        if not len(self.x):
            return
        q, _ = noise(self.x)
        self.x = self.x @ self.F.T
        self.P = self.F @ self.P @ self.F.T
        idx = np.arange(8)
        self.P[:, idx, idx] += q

    def update(self, index: np.ndarray, boxes: np.ndarray) -> None:
        """Correct the filters ``index`` with measured boxes (filterpy ``update``, Joseph form)."""
        index = np.asarray(index, np.int64)
        if not len(index):
            return
        z = to_z(boxes)
        x, P = self.x[index], self.P[index]
        _, r = noise(x)
        H = self.H
        S = H @ P @ H.T
        S[:, np.arange(4), np.arange(4)] += r
        PHt = P @ H.T
        K = np.linalg.solve(S, PHt.transpose(0, 2, 1)).transpose(0, 2, 1)  # P H' S^-1 (S symmetric)
        y = z - x @ H.T
        x = x + np.einsum("nij,nj->ni", K, y)
        I_KH = np.eye(8)[None] - K @ H
        R = np.zeros((len(index), 4, 4))
        R[:, np.arange(4), np.arange(4)] = r
        P = I_KH @ P @ I_KH.transpose(0, 2, 1) + K @ R @ K.transpose(0, 2, 1)
        self.x[index], self.P[index] = x, P
        self.saved_x[index], self.saved_P[index] = x, P

    def boxes(self) -> np.ndarray:
        """Predicted boxes ``x1, y1, x2, y2`` (N, 4)."""
        return to_boxes(self.x)

    def projected(self) -> tuple[np.ndarray, np.ndarray]:
        """Measurement-space mean (N, 4) and covariance ``H P H' + R`` (N, 4, 4), for gating."""
        _, r = noise(self.x)
        S = self.H @ self.P @ self.H.T
        S[:, np.arange(4), np.arange(4)] += r
        return self.x @ self.H.T, S

    def mahalanobis(self, boxes: np.ndarray) -> np.ndarray:
        """Squared Mahalanobis distance (N tracks, M boxes) of boxes to the predictions."""
        mean, S = self.projected()
        z = to_z(boxes)
        if not len(mean) or not len(z):
            return np.zeros((len(mean), len(z)))
        d = z[None, :, :] - mean[:, None, :]  # (N, M, 4)
        L = np.linalg.cholesky(S)
        sol = np.linalg.solve(L[:, None], d[..., None])[..., 0]
        return (sol**2).sum(-1)
