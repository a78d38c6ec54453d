"""Neighbours, headways and overlaps on hand-made tracks with known answers."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from dtdata.dataset.interactions import annotate, overlapping_tracks
from dtdata.dataset.lanes import Lane, LaneMap

LANES = LaneMap(
    [
        Lane(1, np.array([[-100.0, 0.0], [100.0, 0.0]]), 3.5),  # +x
        Lane(2, np.array([[-100.0, 3.5], [100.0, 3.5]]), 3.5),  # +x, left of lane 1
        Lane(3, np.array([[100.0, 10.0], [-100.0, 10.0]]), 3.5),  # -x
    ],
    "declared",
)


def _rows(vehicles: dict[int, tuple[float, float, float]], frame: int = 0) -> pd.DataFrame:
    """vehicles: id -> (x, y, vx)."""
    rows = []
    for tid, (x, y, vx) in vehicles.items():
        rows.append(
            {"frame": frame, "trackId": tid, "xCenter": x, "yCenter": y, "xVelocity": vx, "yVelocity": 0.0,
             "xAcceleration": 0.0, "yAcceleration": 0.0, "heading": 0.0 if vx >= 0 else 180.0}
        )
    return pd.DataFrame(rows)


def test_same_lane_preceding_following_and_bumper_to_bumper_headways() -> None:
    t = _rows({1: (0.0, 0.0, 30.0), 2: (40.0, 0.2, 25.0), 3: (-30.0, -0.3, 30.0), 9: (0.0, 10.0, -30.0)})
    lengths = {1: 4.0, 2: 5.0, 3: 4.0, 9: 4.0}
    out, changes = annotate(t, LANES, lengths, fps=30.0)
    r = out.set_index("trackId")
    assert r.loc[1, "laneId"] == 1 and r.loc[9, "laneId"] == 3
    assert r.loc[1, "precedingId"] == 2 and r.loc[1, "followingId"] == 3
    assert pd.isna(r.loc[2, "precedingId"]) and r.loc[2, "followingId"] == 1
    # dhw = 40 - (4 + 5) / 2; thw = dhw / 30; ttc = dhw / (30 - 25).
    assert r.loc[1, "dhw"] == pytest.approx(35.5)
    assert r.loc[1, "thw"] == pytest.approx(35.5 / 30.0)
    assert r.loc[1, "ttc"] == pytest.approx(35.5 / 5.0)
    # Vehicle 3 is as fast as 1: not closing in, no ttc.
    assert r.loc[3, "dhw"] == pytest.approx(30 - 4.0) and pd.isna(r.loc[3, "ttc"])
    # The -x vehicle has nobody in its lane, and lon velocity is along its own direction.
    assert pd.isna(r.loc[9, "precedingId"]) and r.loc[9, "lonVelocity"] == pytest.approx(30.0)
    assert r.loc[1, "laneOffset"] == pytest.approx(0.0) and r.loc[2, "laneOffset"] == pytest.approx(0.2)
    assert changes == {1: 0, 2: 0, 3: 0, 9: 0}


def test_left_lane_alongside_preceding_and_following() -> None:
    t = _rows({1: (0.0, 0.0, 30.0), 4: (2.0, 3.5, 30.0), 5: (20.0, 3.5, 30.0), 6: (-15.0, 3.5, 30.0)})
    out, _ = annotate(t, LANES, {i: 4.5 for i in (1, 4, 5, 6)}, fps=30.0)
    r = out.set_index("trackId")
    assert r.loc[1, "leftAlongsideId"] == 4
    assert r.loc[1, "leftPrecedingId"] == 5 and r.loc[1, "leftFollowingId"] == 6
    assert pd.isna(r.loc[1, "rightAlongsideId"])
    assert r.loc[4, "rightAlongsideId"] == 1
    # Lane 3 runs the other way: never a neighbour of lane 2.
    assert LANES.neighbours()[2] == (None, 1)


def test_rows_outside_every_lane_have_null_lane_columns() -> None:
    out, _ = annotate(_rows({1: (0.0, 30.0, 30.0)}), LANES, {1: 4.0}, fps=30.0)
    assert out["laneId"].isna().all() and out["lonVelocity"].isna().all()


def test_overlapping_footprints_are_found() -> None:
    t = pd.concat([_rows({1: (0.0, 0.0, 30.0), 2: (3.0, 0.5, 30.0)}), _rows({1: (1.0, 0.0, 30.0), 3: (1.0, 3.5, 30.0)}, 1)])
    found = overlapping_tracks(t, {1: 4.5, 2: 4.5, 3: 4.5}, {1: 1.8, 2: 1.8, 3: 1.8})
    assert found == {1, 2}
