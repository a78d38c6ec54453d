"""Traffic simulation: plausible speeds, no collisions, smooth lane changes."""

from __future__ import annotations

import numpy as np
import pytest

from dtdata.synth.road import RoadLayout
from dtdata.synth.traffic import TrafficSim

DT = 1 / 60


def _run(density: float, seed: int, seconds: float, lanes: int = 3) -> list:
    road = RoadLayout(lanes, (0.0, 5.0), (-20.0, 10.0))
    sim = TrafficSim(road, density, (-150.0, 150.0), DT, 20.0, np.random.default_rng(seed))
    states = []
    for _ in range(int(seconds * 10)):
        states.append(sim.snapshot())
        sim.run_steps(6)
    return [road, *states]


@pytest.fixture(scope="module")
def dense() -> list:
    return _run(30.0, 1, 40.0)


@pytest.fixture(scope="module")
def light() -> list:
    return _run(6.0, 2, 40.0, lanes=2)


@pytest.mark.parametrize("name", ["dense", "light"])
def test_speeds_stay_between_40_and_130_kmh(name: str, request: pytest.FixtureRequest) -> None:
    _, *states = request.getfixturevalue(name)
    speed = np.concatenate([np.hypot(s.vx, s.vy) for s in states]) * 3.6
    assert speed.min() >= 40.0 and speed.max() <= 130.0


@pytest.mark.parametrize("name", ["dense", "light"])
def test_vehicles_in_a_lane_never_overlap(name: str, request: pytest.FixtureRequest) -> None:
    road, *states = request.getfixturevalue(name)
    for s in states:
        lane = road.lane_index(s.y)
        for k in np.unique(lane):
            m = lane == k
            order = np.argsort(s.x[m])
            x, half = s.x[m][order], s.length[m][order] / 2
            assert np.all(x[1:] - half[1:] > x[:-1] + half[:-1]), (
                f"overlap in lane {k} at t={s.time}"
            )


def test_density_is_near_target(dense: list, light: list) -> None:
    for (road, *states), target in ((dense, 30.0), (light, 6.0)):
        seen = np.mean([np.sum(np.abs(s.x) < 150.0) for s in states])
        per_km_lane = seen / 0.3 / road.num_lanes
        assert 0.6 * target < per_km_lane < 1.4 * target


def test_lane_changes_happen_and_are_smooth(dense: list) -> None:
    road, *states = dense
    by_uid: dict[int, list[tuple[float, float, float]]] = {}
    for s in states:
        for u, y, vy in zip(s.uid, s.y, s.vy, strict=True):
            by_uid.setdefault(int(u), []).append((s.time, y, vy))
    changed = 0
    for track in by_uid.values():
        t, y, vy = (np.array(c) for c in zip(*track, strict=True))
        if np.ptp(y) > 3.0:
            changed += 1
            # Lateral speed is the derivative of lateral position and stays gentle.
            mid = 0.5 * (vy[1:] + vy[:-1])
            assert np.allclose(np.diff(y), mid * np.diff(t), atol=0.01)
            assert np.abs(vy).max() < 2.5
    assert changed >= 3


def test_same_seed_same_traffic() -> None:
    a, b = _run(15.0, 7, 3.0)[1:], _run(15.0, 7, 3.0)[1:]
    assert all(
        np.array_equal(s.x, r.x) and np.array_equal(s.y, r.y) for s, r in zip(a, b, strict=True)
    )
    c = _run(15.0, 8, 3.0)[1:]
    assert not np.array_equal(a[-1].x, c[-1].x)
