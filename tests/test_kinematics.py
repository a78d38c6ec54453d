"""Smoothing recovers speed and acceleration from noisy positions and fills gaps."""

from __future__ import annotations

import numpy as np
import pytest

from dtdata.dataset.kinematics import heading_deg, sideways_steps, smooth_track
from dtdata.synth.traffic import cosine_lane_change


def _accelerating_track(noise: float, seed: int = 0):
    fps = 30.0
    f = np.arange(150)
    t = f / fps
    x = 20 * t + 0.5 * 1.5 * t**2  # 20 m/s, accelerating at 1.5 m/s^2
    y = 3.0 + 0 * t
    rng = np.random.default_rng(seed)
    xy = np.stack([x, y], 1) + rng.normal(0, noise, (len(f), 2))
    return f, xy, t, fps


@pytest.mark.parametrize("method", ["rts", "moving-average"])
def test_speed_from_noisy_positions(method: str) -> None:
    f, xy, t, fps = _accelerating_track(noise=0.1)
    k = smooth_track(f, xy, fps, method=method)
    true_speed = 20 + 1.5 * t
    inner = slice(15, -15)
    err_kmh = np.abs(k.speed[inner] - true_speed[inner]) * 3.6
    assert np.median(err_kmh) < (1.0 if method == "rts" else 3.0)


def test_rts_beats_moving_average_on_acceleration() -> None:
    f, xy, t, fps = _accelerating_track(noise=0.1)
    inner = slice(15, -15)
    err = {}
    for method in ("rts", "moving-average"):
        k = smooth_track(f, xy, fps, method=method)
        err[method] = np.median(np.abs(k.ax[inner] - 1.5))
    assert err["rts"] < err["moving-average"]
    assert err["rts"] < 0.5


def test_a_less_certain_position_bends_the_track_less() -> None:
    """Per-row noise (noise_m): ten boxes half a metre off, marked as uncertain, barely move the track."""
    fps = 30.0
    f = np.arange(90)
    xy = np.c_[20.0 * f / fps, np.zeros(90)]
    xy[40:50, 1] += 0.5  # a neighbour joined to the box for a third of a second
    plain = smooth_track(f, xy, fps, outlier_m=0.0)
    noise = np.full(90, 0.15)
    noise[40:50] = 1.5
    weighted = smooth_track(f, xy, fps, outlier_m=0.0, noise_m=noise)
    assert np.abs(weighted.y).max() < 0.5 * np.abs(plain.y).max()
    assert np.abs(weighted.ay).max() < 0.5 * np.abs(plain.ay).max()
    np.testing.assert_allclose(weighted.vx[30:60], 20.0, atol=0.05)


def test_outliers_at_the_start_do_not_bend_the_track() -> None:
    """A vehicle whose first 40 boxes jump 2 m back and forth (a neighbour joined and
    left in turn), then clean boxes: the first rows are left out as outliers, and the
    track there follows the vehicle's speed instead of starting where the first kept
    box is (which put it 13 m off with 16 m/s of speed error)."""
    fps = 30.0
    f = np.arange(150)
    t = f / fps
    rng = np.random.default_rng(3)
    true_x = -12.0 * t
    xy = np.c_[true_x + rng.normal(0, 0.05, len(f)), rng.normal(0, 0.05, len(f))]
    xy[:40, 0] += rng.choice([-2.0, 2.5], 40)
    k = smooth_track(f, xy, fps, outlier_m=1.0)
    assert k.interpolated[:40].all() and not k.interpolated[40:].any()
    assert np.abs(k.x - true_x).max() < 0.3
    np.testing.assert_allclose(k.vx, -12.0, atol=0.3)
    assert np.abs(k.ax).max() < 0.3


def test_gaps_are_filled_and_flagged() -> None:
    f, xy, t, fps = _accelerating_track(noise=0.02)
    keep = np.ones(len(f), bool)
    keep[40:55] = False
    k = smooth_track(f[keep], xy[keep], fps)
    assert len(k.frames) == len(f)
    assert k.interpolated[40:55].all() and not k.interpolated[keep].any()
    true_x = 20 * t + 0.75 * t**2
    assert np.max(np.abs(k.x[40:55] - true_x[40:55])) < 0.3


def test_heading_follows_direction_and_holds_when_slow() -> None:
    vx = np.array([-10.0, -10.0, 0.0, 0.0])
    vy = np.array([0.0, 0.0, 0.0, 0.0])
    h = heading_deg(vx, vy)
    assert h[0] == 180.0 and h[2] == 180.0  # held through the stop
    assert heading_deg(np.array([0.0]), np.array([5.0]))[0] == pytest.approx(90.0)


def test_bad_input_is_refused() -> None:
    with pytest.raises(ValueError, match="strictly increasing"):
        smooth_track(np.array([0, 0, 1]), np.zeros((3, 2)), 30.0)


def test_a_lane_change_is_followed_with_the_lateral_jerk() -> None:
    # 3.5 m across in 2.5 s: the lateral acceleration is a cosine of peak
    # 3.5 / 2 * (pi / 2.5)**2 = 2.76 m/s². Five draws of 3 cm position noise, so that
    # the bounds hold for the smoother and not for one draw (with a single draw the
    # ratio of the two errors below ranges 0.67-0.78 from seed to seed).
    frames, xy, true_ay = cosine_lane_change(duration=2.5)
    peak = np.abs(true_ay).max()
    sq_plain, sq_lateral = [], []
    for seed in range(5):
        noisy = xy + np.random.default_rng(seed).normal(0, 0.03, xy.shape)
        plain = smooth_track(frames, noisy, 30.0)
        lateral = smooth_track(frames, noisy, 30.0, lateral_jerk_std=1.0)
        sq_plain.append(np.mean((plain.ay - true_ay) ** 2))
        sq_lateral.append(np.mean((lateral.ay - true_ay) ** 2))
        # The manoeuvre keeps its peak (within 20 %) instead of being flattened:
        # 0.1 m/s³ of jerk alone reaches two thirds of it (1.8 m/s²).
        assert np.abs(lateral.ay).max() > 0.8 * peak
        # Along the road the car keeps its 25 m/s as before.
        assert np.abs(lateral.vx - 25.0).max() < 1.2 * np.abs(plain.vx - 25.0).max() + 0.05
    err_plain, err_lateral = np.sqrt(np.mean(sq_plain)), np.sqrt(np.mean(sq_lateral))
    # Without the lateral jerk the error is mostly the manoeuvre smoothed into a
    # drift (a bias, the same in every draw): over 40 % of its RMS of 1.08 m/s².
    assert err_plain > 0.45
    # With it, at least a fifth less (docs/accuracy.md: 0.33-0.36 against 0.48 m/s²,
    # 0.34 against 0.48 here); a lateral model that is not used gives the same error.
    assert err_lateral < 0.8 * err_plain


def test_a_track_that_holds_its_lane_is_smoothed_as_before() -> None:
    frames = np.arange(240)
    xy = np.c_[25.0 * frames / 30.0, np.full(240, 1.75)] + np.random.default_rng(5).normal(0, 0.1, (240, 2))
    plain = smooth_track(frames, xy, 30.0)
    lateral = smooth_track(frames, xy, 30.0, lateral_jerk_std=1.0)
    np.testing.assert_array_equal(lateral.ay, plain.ay)


def test_a_track_that_is_mostly_a_lane_change_is_seen_moving_sideways_across_the_road() -> None:
    # 3 s of track, all of it inside a 3 s lane change: its own chord is tilted by the
    # manoeuvre, and across that chord it hardly moves.
    frames, xy, true_ay = cosine_lane_change(3.0, seconds=3.0, start=0.0)
    plain = smooth_track(frames, xy, 30.0)
    states = (plain.x, plain.vx, plain.ax, plain.y, plain.vy, plain.ay)
    assert sideways_steps(states, 30.0) is None
    on, normal = sideways_steps(states, 30.0, np.array([1.0, 0.0]))
    assert on.mean() > 0.5 and abs(normal @ [0.0, 1.0]) == pytest.approx(1.0)
    # A direction far from the track's (a crossing street) is not used: its chord is.
    assert sideways_steps(states, 30.0, np.array([0.0, 1.0])) is None
    road = smooth_track(frames, xy, 30.0, lateral_jerk_std=1.0, travel_axis=np.array([1.0, 0.0]))
    chord = smooth_track(frames, xy, 30.0, lateral_jerk_std=1.0)
    assert np.sqrt(np.mean((road.ay - true_ay) ** 2)) < np.sqrt(np.mean((chord.ay - true_ay) ** 2))
