"""SORT keeps identities of crossing-free moving boxes and starts ids at 1."""

from __future__ import annotations

import numpy as np

from dtdata.track.sort import SortTracker
from dtdata.types import Detections


def _run(tracker: SortTracker, n: int, gap: set[int] = frozenset()):
    rows = []
    for f in range(n):
        boxes = []
        if f not in gap:
            boxes.append([10 + 8 * f, 100, 60 + 8 * f, 125])  # moving right
        boxes.append([400, 50 + 6 * f, 420, 90 + 6 * f])  # moving down
        d = Detections(f, np.array(boxes, float), np.ones(len(boxes)), space="reference")
        rows.extend(tracker.update(d))
    return rows


def test_two_vehicles_keep_their_ids() -> None:
    rows = _run(SortTracker(min_hits=3), 30)
    ids = {r[1] for r in rows}
    assert ids == {1, 2}
    assert len(rows) == 60  # tentative rows are reported once confirmed


def test_track_survives_a_short_gap() -> None:
    rows = _run(SortTracker(max_age=5), 30, gap={12, 13, 14})
    assert {r[1] for r in rows} == {1, 2}


def test_ids_restart_per_instance() -> None:
    a = {r[1] for r in _run(SortTracker(), 10)}
    b = {r[1] for r in _run(SortTracker(), 10)}
    assert a == b == {1, 2}
