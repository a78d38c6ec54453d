"""Smoothed kinematics of one ground trajectory.

Two methods:

- ``rts`` (default): a constant-acceleration Kalman filter over x and y
  (filterpy ``KalmanFilter``, white-noise jerk) run forward, then a
  Rauch-Tung-Striebel smoother backward. Frames without a detection are
  predicted by the filter and smoothed like the rest, and flagged. Where
  the vehicle moves sideways (a lane change, :func:`sideways_steps`), the
  track is smoothed again with a larger jerk across its direction of
  travel there (``lateral_jerk_std``).
- ``moving-average``: gaps filled linearly, positions averaged over a
  centred window, velocities and accelerations by central differences of
  the averaged signal, each averaged again.

Example:
    >>> import numpy as np
    >>> t = np.arange(30)
    >>> k = smooth_track(t, np.stack([t * 1.0, t * 0.0], 1), fps=10.0)
    >>> round(float(k.speed[15]), 3)
    10.0
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Kinematics", "sideways_steps", "smooth_track", "travel_axis"]

# Below this speed (m/s) the heading is held from the last faster frame.
_HEADING_MIN_SPEED = 0.5


@dataclass(frozen=True)
class Kinematics:
    """Smoothed states of one track on every frame from its first to its last.

    All arrays have one entry per frame in ``frames``; positions in metres,
    velocities in m/s, accelerations in m/s², heading in degrees.
    """

    frames: np.ndarray
    x: np.ndarray
    y: np.ndarray
    vx: np.ndarray
    vy: np.ndarray
    ax: np.ndarray
    ay: np.ndarray
    interpolated: np.ndarray

    @property
    def speed(self) -> np.ndarray:
        """Speed in m/s."""
        return np.hypot(self.vx, self.vy)

    @property
    def heading(self) -> np.ndarray:
        """Heading in degrees, counter-clockwise from the ground x axis, in (-180, 180]."""
        return heading_deg(self.vx, self.vy)


def heading_deg(vx: np.ndarray, vy: np.ndarray) -> np.ndarray:
    """Heading of velocity vectors, held through slow frames."""
    h = np.degrees(np.arctan2(vy, vx))
    h = np.where(h <= -180.0, 180.0, h)
    fast = np.hypot(vx, vy) >= _HEADING_MIN_SPEED
    if fast.any() and not fast.all():
        idx = np.where(fast, np.arange(len(h)), -1)
        idx = np.maximum.accumulate(idx)
        first = int(np.argmax(fast))
        idx[idx < 0] = first
        h = h[idx]
    return h


def smooth_track(
    frames: np.ndarray,
    xy: np.ndarray,
    fps: float,
    method: str = "rts",
    position_noise_m: float = 0.15,
    jerk_std: float = 0.1,
    window: int = 5,
    outlier_m: float = 0.0,
    noise_m: np.ndarray | None = None,
    lateral_jerk_std: float = 0.0,
    travel_axis: np.ndarray | None = None,
) -> Kinematics:
    """Smooth one track's ground positions into positions, velocities, accelerations.

    Args:
        frames: (N,) increasing frame indices with a measurement.
        xy: (N, 2) measured ground positions in metres.
        fps: Frame rate in Hz.
        method: ``rts`` or ``moving-average``.
        position_noise_m: Standard deviation of a measured position (rts).
        jerk_std: Standard deviation of the white-noise jerk in m/s³ (rts):
            larger follows manoeuvres faster, smaller smooths more.
        window: Moving-average window in frames (moving-average).
        outlier_m: When positive, measurements farther than this from the
            smoothed path (and than 5 robust standard deviations of the
            track's residuals) are left out and the track smoothed again,
            up to twice; those rows count as interpolated. A box cut by an
            unseen border, two vehicles merged into one blob, or a fragment
            would otherwise bend the whole track: with a smooth motion model
            one such position shifts the speed for a second or more.
        noise_m: Optional (N,) standard deviation of each measured position
            (rts), in place of ``position_noise_m``: a measurement known to
            be less certain then bends the track less.
        lateral_jerk_std: When larger than ``jerk_std`` (rts), the white-noise
            jerk across the track's direction of travel while the vehicle
            moves sideways (a lane change, :func:`sideways_steps`): the track
            is smoothed again with it there, so that the lateral manoeuvre is
            followed instead of being smoothed into a slow drift.
        travel_axis: Optional (2,) ground direction of the road (sign free),
            across which "sideways" is measured (see :func:`sideways_steps`).

    Returns:
        Kinematics on every frame from ``frames[0]`` to ``frames[-1]``.
    """
    frames = np.asarray(frames, dtype=np.int64)
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    if len(frames) != len(xy) or len(frames) == 0:
        raise ValueError("smooth_track: expected as many positions as frames, at least one")
    if np.any(np.diff(frames) <= 0):
        raise ValueError("smooth_track: frames must be strictly increasing")
    if method not in ("rts", "moving-average"):
        raise ValueError(f"smoothing method: expected 'rts' or 'moving-average', got {method!r}")
    full = np.arange(frames[0], frames[-1] + 1)
    sigmas = np.full(len(frames), float(position_noise_m)) if noise_m is None else np.asarray(noise_m, np.float64)
    keep = np.ones(len(frames), dtype=bool)
    for _ in range(3):
        f, p = frames[keep], xy[keep]
        if method == "rts":
            states = _rts(full, f, p, 1.0 / fps, sigmas[keep], jerk_std)
        else:
            states = _moving_average(full, f, p, 1.0 / fps, window)
        if outlier_m <= 0 or len(frames) < 10:
            break
        x, _, _, y, _, _ = states
        idx = frames - frames[0]
        resid = np.hypot(xy[:, 0] - x[idx], xy[:, 1] - y[idx])
        mad = float(np.median(np.abs(resid[keep] - np.median(resid[keep]))))
        limit = max(outlier_m, 5 * 1.4826 * mad)
        new_keep = resid <= limit
        # Never drop the track's majority, and stop when nothing changes.
        if new_keep.sum() < 0.5 * len(frames) or np.array_equal(new_keep, keep):
            break
        keep = new_keep
    if method == "rts" and lateral_jerk_std > jerk_std:
        sideways = sideways_steps(states, fps, travel_axis)
        if sideways is not None:
            states = _rts(full, frames[keep], xy[keep], 1.0 / fps, sigmas[keep], jerk_std, sideways, lateral_jerk_std)
    have = np.zeros(len(full), dtype=bool)
    have[frames[keep] - frames[0]] = True
    x, vx, ax, y, vy, ay = states
    return Kinematics(full, x, y, vx, vy, ax, ay, ~have)


def sideways_steps(
    states: tuple[np.ndarray, ...], fps: float, axis: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray] | None:
    """Frames of a smoothed track where the vehicle moves sideways, and the unit normal of its travel.

    The direction of travel is ``axis`` (the road's) when the track's chord
    (first to last position) runs within ``_AXIS_TOLERANCE_DEG`` of it, else
    the chord itself: a track that is mostly a lane change has a chord
    tilted by its own manoeuvre, across which it hardly moves. A track
    shorter than ``_MIN_CHORD_M`` has none. A run of frames whose speed
    across it exceeds ``_SIDEWAYS_SPEED`` and which shifts the vehicle by at
    least ``_SIDEWAYS_SHIFT_M`` across is a lateral manoeuvre (a lane change
    moves a vehicle 3 to 4 m across in 3 to 6 s; noise and a drift within a
    lane move it a few centimetres); each is widened by ``_SIDEWAYS_PAD_S``
    on either side, to take in its start and end.

    Returns:
        (N,) bool per frame of ``states`` and the (2,) ground normal, or None
        when the vehicle never moves sideways.
    """
    x, vx, _, y, vy, _ = states
    chord = np.array([x[-1] - x[0], y[-1] - y[0]])
    length = float(np.hypot(*chord))
    if length < _MIN_CHORD_M:
        return None
    direction = chord / length
    if axis is not None:
        a = np.asarray(axis, np.float64) / np.hypot(*axis)
        if abs(float(a @ direction)) >= np.cos(np.radians(_AXIS_TOLERANCE_DEG)):
            direction = a
    normal = np.array([-direction[1], direction[0]])
    lateral = vx * normal[0] + vy * normal[1]
    fast = np.abs(lateral) > _SIDEWAYS_SPEED
    on = np.zeros(len(x), dtype=bool)
    bounds = np.flatnonzero(np.diff(np.r_[0, fast.astype(np.int8), 0]))
    pad = int(round(_SIDEWAYS_PAD_S * fps))
    for a, b in zip(bounds[::2], bounds[1::2], strict=True):
        if abs(float(lateral[a:b].sum())) / fps >= _SIDEWAYS_SHIFT_M:
            on[max(0, a - pad) : b + pad] = True
    return (on, normal) if on.any() else None


def travel_axis(grounds: list[np.ndarray]) -> np.ndarray | None:
    """Main direction of travel of a recording (sign free): the road's on a straight section.

    The chords (first to last position) of the tracks' ground positions
    (each (N, 2)), weighted by their length, give it as the main axis of
    their second-moment matrix; None without a track whose chord is at
    least ``_MIN_CHORD_M`` long. :func:`sideways_steps` measures across it.
    """
    chords = np.array([g[-1] - g[0] for g in grounds if len(g) >= 2]).reshape(-1, 2)
    lengths = np.hypot(chords[:, 0], chords[:, 1])
    ok = lengths >= _MIN_CHORD_M
    if not ok.any():
        return None
    d = chords[ok] / lengths[ok, None]
    m = np.einsum("n,ni,nj->ij", lengths[ok], d, d)
    return np.linalg.eigh(m)[1][:, -1]


def _rts(
    full: np.ndarray,
    frames: np.ndarray,
    xy: np.ndarray,
    dt: float,
    sigmas: np.ndarray,
    jerk: float,
    sideways: tuple[np.ndarray, np.ndarray] | None = None,
    lateral_jerk: float = 0.0,
) -> tuple[np.ndarray, ...]:
    # filterpy imports scipy.stats (a second at start-up): loaded when a track is first smoothed.
    from filterpy.common import Q_discrete_white_noise
    from filterpy.kalman import KalmanFilter

    kf = KalmanFilter(dim_x=6, dim_z=2)
    f1 = np.array([[1.0, dt, dt * dt / 2], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
    kf.F = np.kron(np.eye(2), f1)
    kf.H = np.zeros((2, 6))
    kf.H[0, 0] = kf.H[1, 3] = 1.0
    sigma = float(sigmas[0])
    kf.R = np.eye(2) * sigma**2
    kf.Q = Q_discrete_white_noise(dim=3, dt=dt, var=jerk**2, block_size=2)
    v0 = np.zeros(2)
    if len(frames) >= 2:
        k = min(len(frames) - 1, 5)
        v0 = (xy[k] - xy[0]) / ((frames[k] - frames[0]) * dt)
    # The prior stands at the span's first frame: where the first measurements
    # were left out as outliers, that is before the first one kept, and the
    # vehicle is placed there by its velocity, as uncertain as that makes it.
    lead = (frames[0] - full[0]) * dt
    x0 = xy[0] - v0 * lead
    var_pos = sigma**2 + _PRIOR_SPEED_VAR * lead**2
    kf.x = np.array([[x0[0]], [v0[0]], [0.0], [x0[1]], [v0[1]], [0.0]])
    kf.P = np.diag([var_pos, _PRIOR_SPEED_VAR, 25.0, var_pos, _PRIOR_SPEED_VAR, 25.0])
    zs: list[np.ndarray | None] = [None] * len(full)
    Rs = [kf.R] * len(full)
    for f, p, sd in zip(frames, xy, sigmas, strict=True):
        zs[f - full[0]] = p.reshape(2, 1)
        Rs[f - full[0]] = np.eye(2) * sd**2
    Qs = None
    if sideways is not None:
        on, n = sideways
        unit = Q_discrete_white_noise(dim=3, dt=dt, var=1.0)
        across = np.kron(jerk**2 * np.eye(2) + (lateral_jerk**2 - jerk**2) * np.outer(n, n), unit)
        Qs = [across if o else kf.Q for o in on]
    means, covs, _, _ = kf.batch_filter(zs, Rs=Rs, Qs=Qs)
    xs, _, _, _ = kf.rts_smoother(means, covs, Qs=Qs)
    s = xs[:, :, 0]
    return s[:, 0], s[:, 1], s[:, 2], s[:, 3], s[:, 4], s[:, 5]


# Prior variance of a track's first velocity ((m/s)²) in the RTS smoother.
_PRIOR_SPEED_VAR = 25.0


# Lateral manoeuvres (sideways_steps): tracks shorter than _MIN_CHORD_M have no direction
# of travel; a run faster than _SIDEWAYS_SPEED (m/s) across it that moves the vehicle at
# least _SIDEWAYS_SHIFT_M is one, widened by _SIDEWAYS_PAD_S on either side.
_MIN_CHORD_M = 10.0
_AXIS_TOLERANCE_DEG = 15.0
_SIDEWAYS_SPEED = 0.3
_SIDEWAYS_SHIFT_M = 1.0
_SIDEWAYS_PAD_S = 1.0


def _centred_mean(a: np.ndarray, window: int) -> np.ndarray:
    if window <= 1 or len(a) < 3:
        return a.copy()
    w = min(window, len(a) if len(a) % 2 else len(a) - 1)
    half = w // 2
    padded = np.pad(a, half, mode="edge")
    return np.convolve(padded, np.ones(w) / w, mode="valid")


def _moving_average(
    full: np.ndarray, frames: np.ndarray, xy: np.ndarray, dt: float, window: int
) -> tuple[np.ndarray, ...]:
    out = []
    for axis in (0, 1):
        p = _centred_mean(np.interp(full, frames, xy[:, axis]), window)
        v = _centred_mean(np.gradient(p, dt) if len(p) > 1 else np.zeros_like(p), window)
        a = _centred_mean(np.gradient(v, dt) if len(v) > 1 else np.zeros_like(v), window)
        out.extend([p, v, a])
    return tuple(out)
