"""Lanes: projection, inference, hysteresis, declared lanes from the recipe."""

from __future__ import annotations

import numpy as np
import pytest

from dtdata.dataset.lane_inference import infer_lanes
from dtdata.dataset.lanes import (
    Lane,
    LaneMap,
    lane_map_for,
    lane_sequence,
    lanes_from_markings,
)
from dtdata.errors import RecipeError
from dtdata.recipe import parse_recipe


def test_project_gives_arc_length_and_left_positive_offset() -> None:
    # An L-shaped centre line: 10 m along +x, then 10 m along +y.
    lane = Lane(1, np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]]), 3.5)
    along, offset, tan = lane.project(np.array([[5.0, 1.0], [11.0, 5.0], [-2.0, -0.5]]))
    assert along == pytest.approx([5.0, 15.0, -2.0])
    assert offset == pytest.approx([1.0, -1.0, -0.5])  # right of the +y leg is +x
    assert tan[1] == pytest.approx([0.0, 1.0])


def test_locate_picks_the_lane_whose_width_contains_the_point() -> None:
    lanes = LaneMap(
        [Lane(1, np.array([[0.0, 0.0], [100.0, 0.0]]), 3.5), Lane(2, np.array([[0.0, 3.5], [100.0, 3.5]]), 3.5)],
        "declared",
    )
    lane, along, offset = lanes.locate(np.array([[10.0, 0.5], [10.0, 2.0], [10.0, 9.0]]))
    assert lane.tolist() == [1, 2, 0]
    assert offset[:2] == pytest.approx([0.5, -1.5])
    assert np.isnan(along[2])
    assert lanes.neighbours() == {1: (2, None), 2: (None, 1)}


def _road_rows(rng: np.random.Generator, centres: dict[float, int], n_per_lane: int = 200) -> tuple[np.ndarray, np.ndarray]:
    xy, v = [], []
    for y, direction in centres.items():
        x = rng.uniform(-50, 50, n_per_lane)
        xy.append(np.c_[x, y + rng.normal(0, 0.15, n_per_lane)])
        v.append(np.c_[np.full(n_per_lane, 25.0 * direction), rng.normal(0, 0.05, n_per_lane)])
    return np.concatenate(xy), np.concatenate(v)


def test_inferred_lanes_keep_an_empty_middle_lane_and_number_by_y() -> None:
    rng = np.random.default_rng(0)
    # +x: lanes at -10.25 and -3.25 used, -6.75 empty; -x: 3.25, 6.75, 10.25.
    xy, v = _road_rows(rng, {-10.25: 1, -3.25: 1, 3.25: -1, 6.75: -1, 10.25: -1})
    lanes = infer_lanes(xy, v)
    centres = [float(ln.centerline[:, 1].mean()) for ln in lanes.lanes]
    assert centres == pytest.approx([-10.25, -6.75, -3.25, 3.25, 6.75, 10.25], abs=0.1)
    assert [ln.id for ln in lanes.lanes] == [1, 2, 3, 4, 5, 6]
    assert all(ln.width == pytest.approx(3.5, abs=0.1) for ln in lanes.lanes)
    # Lanes run in their driving direction.
    assert lanes.direction_x(1) > 0.99 and lanes.direction_x(6) < -0.99


def _painted_road(
    solid: tuple[float, ...],
    dashed: tuple[float, ...],
    road: float = 90.0,
    paint: float = 220.0,
    edge: float = 14.0,
    gap: tuple[float, float] | None = None,
):
    """A picture sampler of a road along x: solid and dashed (6 m on, 12 m off) lines 0.15 m wide at these y.

    The picture ends at ``|y| = edge``; solid lines are broken for ``gap`` (x from, to).
    """

    def sample(points: np.ndarray) -> np.ndarray:
        x, y = points[:, 0], points[:, 1]
        out = np.full(len(points), road)
        broken = (x >= gap[0]) & (x < gap[1]) if gap else np.zeros(len(x), bool)
        for y0 in solid:
            out[(np.abs(y - y0) <= 0.075) & ~broken] = paint
        for y0 in dashed:
            out[(np.abs(y - y0) <= 0.075) & ((x % 18.0) < 6.0)] = paint
        out[np.abs(y) > edge] = np.nan
        return out

    return sample


# The two-way road of the synthetic flights: 3 lanes of 3.5 m each way, a 3 m median.
_EDGES, _DIVIDERS = (-12.0, -1.5, 1.5, 12.0), (-8.5, -5.0, 5.0, 8.5)


def test_an_unused_inner_lane_is_found_from_the_dashed_line_beside_it() -> None:
    rng = np.random.default_rng(1)
    # -x traffic used only 6.75 and 10.25: its inner lane at 3.25 is empty.
    xy, v = _road_rows(rng, {-10.25: 1, -6.75: 1, -3.25: 1, 6.75: -1, 10.25: -1})
    plain = infer_lanes(xy, v)
    assert [float(ln.centerline[:, 1].mean()) for ln in plain.lanes][3:] == pytest.approx([6.75, 10.25], abs=0.1)
    lanes = infer_lanes(xy, v, _painted_road(_EDGES, _DIVIDERS))
    centres = [float(ln.centerline[:, 1].mean()) for ln in lanes.lanes]
    assert centres == pytest.approx([-10.25, -6.75, -3.25, 3.25, 6.75, 10.25], abs=0.1)
    assert [ln.id for ln in lanes.lanes] == [1, 2, 3, 4, 5, 6]
    assert lanes.direction_x(4) < -0.99  # the added lane runs with its carriageway
    assert len(lanes.warnings) == 1 and ", 3.3) m" in lanes.warnings[0] and "no vehicle" in lanes.warnings[0]
    # An unused outer lane is found the same way (numbering is unchanged by it).
    xy, v = _road_rows(rng, {-6.75: 1, -3.25: 1, 3.25: -1, 6.75: -1, 10.25: -1})
    lanes = infer_lanes(xy, v, _painted_road(_EDGES, _DIVIDERS))
    assert len(lanes.lanes) == 6 and float(lanes.lanes[0].centerline[:, 1].mean()) == pytest.approx(-10.25, abs=0.1)


def test_lanes_are_not_added_past_a_solid_line_or_without_lane_lines() -> None:
    rng = np.random.default_rng(2)
    xy, v = _road_rows(rng, {-10.25: 1, -6.75: 1, -3.25: 1, 6.75: -1, 10.25: -1})
    # The line beside the empty lane is solid (e.g. a lane closed off): it ends the carriageway.
    solid = infer_lanes(xy, v, _painted_road((*_EDGES, 5.0), (-8.5, -5.0, 8.5)))
    # A road without lane lines, and a picture without contrast, add nothing.
    bare = infer_lanes(xy, v, _painted_road((), ()))
    faint = infer_lanes(xy, v, _painted_road(_EDGES, _DIVIDERS, paint=110.0))
    # A solid edge line with a long gap in it (a lay-by entrance) is not a dashed one.
    gapped = infer_lanes(xy, v, _painted_road((-12.0, -1.5, 1.5, 5.0, 12.0), (-8.5, -5.0, 8.5), gap=(-40.0, 5.0)))
    for lanes in (solid, bare, faint, gapped):
        assert len(lanes.lanes) == 5 and not lanes.warnings
    # Traffic that puts the lanes 3.25 m apart (the painted ones are 3.5 m) still finds the solid
    # edge line 0.4 m farther out than half a lane width, and adds nothing past it.
    xy, v = _road_rows(rng, {-9.9: 1, -6.65: 1, -3.4: 1, 3.25: -1, 6.75: -1, 10.25: -1})
    off = infer_lanes(xy, v, _painted_road(_EDGES, _DIVIDERS))
    assert len(off.lanes) == 6 and not off.warnings
    # The picture's edge ends the search too: past dashed outer lines, no lane is guessed beyond it.
    xy, v = _road_rows(rng, {-10.25: 1, -6.75: 1, -3.25: 1, 3.25: -1, 6.75: -1, 10.25: -1})
    cut = infer_lanes(xy, v, _painted_road((-1.5, 1.5), (*_DIVIDERS, -12.0, 12.0), edge=12.5))
    wide = infer_lanes(xy, v, _painted_road((-1.5, 1.5), (*_DIVIDERS, -12.0, 12.0), edge=16.0))
    assert len(cut.lanes) == 6 and len(wide.lanes) == 8


def test_inference_without_moving_vehicles_gives_no_lanes() -> None:
    lanes = infer_lanes(np.zeros((5, 2)), np.zeros((5, 2)))
    assert lanes.lanes == [] and lanes.warnings


def test_hysteresis_ignores_weaving_on_a_marking_and_counts_a_real_change() -> None:
    lanes = LaneMap(
        [Lane(1, np.array([[0.0, 0.0], [100.0, 0.0]]), 3.5), Lane(2, np.array([[0.0, 3.5], [100.0, 3.5]]), 3.5)],
        "declared",
    )
    # 30 frames on lane 1, 20 frames weaving across the marking at y = 1.75, then a change into lane 2.
    y = np.r_[np.zeros(30), 1.75 + 0.1 * np.sign(np.sin(np.arange(20))), np.linspace(1.8, 3.5, 10), np.full(30, 3.5)]
    xy = np.c_[np.arange(len(y)), y]
    raw, _, _ = lanes.locate(xy)
    _, offset = lanes.project_all(xy)
    seq, changes = lane_sequence(raw, {1: offset[:, 0], 2: offset[:, 1]}, {1: 1.75, 2: 1.75}, 0.3, 15)
    assert changes == 1
    # The change is dated to the first frame of the final run in lane 2.
    start = int(np.flatnonzero(raw != 2)[-1]) + 1
    assert 40 <= start <= 50
    assert (seq[:start] == 1).all() and (seq[start:] == 2).all()
    # Without hysteresis the weaving alone would be many changes.
    assert np.count_nonzero(np.diff(raw) != 0) > 5


def test_markings_make_lanes_between_consecutive_lines() -> None:
    lines = [np.array([[0.0, y], [100.0, y]]) for y in (-7.0, -3.5, 0.0)]
    lanes = lanes_from_markings([lines])
    assert [ln.id for ln in lanes] == [1, 2]
    assert lanes[0].width == pytest.approx(3.5)
    assert lanes[0].centerline[:, 1] == pytest.approx(-5.25)
    with pytest.raises(RecipeError, match=r"lanes.markings\[0\]\[1\]: marking runs the other way"):
        lanes_from_markings([[lines[0], lines[1][::-1]]])


def _recipe_with_lanes(lanes: dict) -> dict:
    return {
        "dataset": {"name": "t"},
        "flights": [
            {"id": "f", "synthetic": {"altitude": 50, "view": "top-down", "seconds": 1}, "lanes": lanes}
        ],
    }


def test_recipe_declares_lanes_in_reference_pixels() -> None:
    recipe = parse_recipe(
        _recipe_with_lanes({"space": "reference", "centerlines": [{"points": [[0, 100], [1000, 100]], "width": 3.0}]})
    )
    spec = recipe.flights[0].lanes
    assert spec.space == "reference" and spec.centerlines[0][2] == 3.0
    lane_map = lane_map_for(spec, lambda p: p / 10.0, np.zeros((0, 2)), np.zeros((0, 2)))
    assert lane_map.lanes[0].centerline.tolist() == [[0.0, 10.0], [100.0, 10.0]]
    assert lane_map.source == "declared"


def test_recipe_lanes_need_exactly_one_of_centerlines_or_markings() -> None:
    with pytest.raises(RecipeError, match=r"flights\[0\].lanes: expected exactly one of"):
        parse_recipe(_recipe_with_lanes({"space": "ground"}))


def test_declared_lanes_that_miss_the_road_are_reported() -> None:
    recipe = parse_recipe(_recipe_with_lanes({"centerlines": [{"points": [[0, 0], [100, 0]]}]}))
    xy = np.c_[np.linspace(0, 100, 50), np.full(50, 20.0)]
    lane_map = lane_map_for(recipe.flights[0].lanes, lambda p: p, xy, np.zeros_like(xy), "flights[0].lanes")
    assert any("outside every declared lane" in w for w in lane_map.warnings)


def _curved_road(radius: float, seed: int, seed_changes_lane: bool = False) -> tuple[np.ndarray, ...]:
    """Rows of a 3+3-lane road curving left on a circle of ``radius`` centred at (0, radius).

    Lane centres at offsets -10.25, -6.75, -3.25 (towards +x at the origin,
    laneIndex 1 to 3) and 3.25, 6.75, 10.25 (the other way, 4 to 6), 240 m
    of the arc in view, a quarter of the vehicles changing lane (quintic, 4 s).
    With ``seed_changes_lane`` the vehicle that gets furthest changes lane.

    Returns:
        xy, velocities, track ids and the true lane of each row.
    """
    rng = np.random.default_rng(seed)
    centre = {k: (-1.0 if k <= 3 else 1.0) * (1.5 + ((3 - k + 0.5) if k <= 3 else (k - 3.5)) * 3.5) for k in range(1, 7)}
    t = np.arange(0, 8, 1 / 25)
    xy, v, tid, truth = [], [], [], []
    for i in range(60):
        lane = int(rng.integers(1, 7))
        direction = 1 if lane <= 3 else -1
        start = -160.0 if (seed_changes_lane and i == 0) else rng.uniform(-170, 120)
        speed = 40.0 if (seed_changes_lane and i == 0) else rng.uniform(20, 30)
        s = direction * (start + speed * t)
        n = np.full(len(t), centre[lane])
        lanes = np.full(len(t), lane)
        other = lane + (1 if lane in (1, 2, 4, 5) else -1)
        if (seed_changes_lane and i == 0) or rng.random() < 0.25:
            u = np.clip((t - rng.uniform(1, 3)) / 4.0, 0, 1)
            n = centre[lane] + (centre[other] - centre[lane]) * u**3 * (10 - 15 * u + 6 * u * u)
            lanes = np.where(np.abs(n - centre[other]) < 1.75, other, lane)
        n = n + rng.normal(0, 0.05)
        phi, rho = s / radius, radius - n
        p = np.c_[rho * np.sin(phi), radius - rho * np.cos(phi)]
        seen = np.abs(s) < 120
        if seen.sum() < 10:
            continue
        xy.append(p[seen])
        v.append(np.gradient(p, t, axis=0)[seen])
        tid.append(np.full(seen.sum(), i))
        truth.append(lanes[seen])
    return tuple(np.concatenate(a) for a in (xy, v, tid, truth))


@pytest.mark.parametrize(("radius", "seed_changes_lane"), [(150.0, False), (150.0, True), (600.0, True)])
def test_lanes_follow_a_curved_road_and_are_numbered_across_it(radius: float, seed_changes_lane: bool) -> None:
    xy, v, tid, truth = _curved_road(radius, 3, seed_changes_lane)
    lanes = infer_lanes(xy, v, track=tid)
    assert lanes.ids == [1, 2, 3, 4, 5, 6] and not lanes.warnings
    raw, _, _ = lanes.locate(xy)
    assert np.mean(raw == truth) >= 0.995
    # Each centre line lies on its true arc: radius - offset from the circle's centre.
    for ln, offset in zip(lanes.lanes, (-10.25, -6.75, -3.25, 3.25, 6.75, 10.25), strict=True):
        r = np.hypot(ln.centerline[:, 0], ln.centerline[:, 1] - radius)
        assert np.abs(r - (radius - offset)).max() < 0.25, (ln.id, np.abs(r - (radius - offset)).max())
        assert ln.width == pytest.approx(3.5, abs=0.1)
    # Lanes 1-3 run towards +x at the origin, 4-6 the other way.
    assert lanes.direction_x(1) > 0 and lanes.direction_x(4) < 0


def test_lanes_end_where_vehicles_stop_driving_and_a_crossing_road_gets_its_own() -> None:
    rng = np.random.default_rng(4)
    xy, v, tid = [], [], []
    # A 2+2-lane road along x seen from x = -80 to 80; a 1+1-lane road along y crossing it.
    for i in range(40):
        lane = int(rng.integers(0, 4))
        direction = 1 if lane < 2 else -1
        x = np.arange(-80, 80, 1.5)[:: direction]
        xy.append(np.c_[x, np.full(len(x), (-5.25, -1.75, 1.75, 5.25)[lane] + rng.normal(0, 0.1))])
        v.append(np.c_[np.full(len(x), 15.0 * direction), np.zeros(len(x))])
        tid.append(np.full(len(x), i))
    for i in range(25):
        lane = int(rng.integers(0, 2))
        y = np.arange(-60, 60, 1.5)[:: 1 if lane == 0 else -1]
        xy.append(np.c_[np.full(len(y), (1.75, -1.75)[lane] + rng.normal(0, 0.1)), y])
        v.append(np.c_[np.zeros(len(y)), np.full(len(y), 15.0 if lane == 0 else -15.0)])
        tid.append(np.full(len(y), 100 + i))
    xy, v, tid = (np.concatenate(a) for a in (xy, v, tid))
    lanes = infer_lanes(xy, v, track=tid)
    assert len(lanes.lanes) == 6
    along_x = [ln for ln in lanes.lanes if abs(lanes.direction_x(ln.id)) > 0.99]
    assert [round(float(ln.centerline[:, 1].mean()), 1) for ln in along_x] == pytest.approx([-5.25, -1.75, 1.75, 5.25], abs=0.15)
    # Beyond where anyone drove (x = 100 on road A, y = -90 on road B) and off both roads: no lane.
    raw, _, _ = lanes.locate(np.array([[100.0, -1.75], [1.75, -90.0], [40.0, 30.0], [-60.0, -1.75]]))
    assert raw[:3].tolist() == [0, 0, 0] and raw[3] == 2


def test_projection_through_the_vertex_tree_matches_every_segment() -> None:
    from dtdata.dataset.lanes import project_onto_line

    rng = np.random.default_rng(5)
    phi = np.linspace(0, 1.2, 120)
    line = np.c_[200 * np.sin(phi), 200 - 200 * np.cos(phi)]
    lane = Lane(1, line, 3.5)
    pts = line[rng.integers(0, 120, 500)] + rng.normal(0, 6, (500, 2))
    fast = lane.project(pts)
    slow = project_onto_line(line, pts)
    for a, b in zip(fast, slow, strict=True):
        assert a == pytest.approx(b, abs=1e-9)
