"""The one table of vehicle classes: every stage names the same class for the same size."""

from __future__ import annotations

import numpy as np
import pytest

from dtdata.detect.motion.split import class_dims
from dtdata.vehicles import CLASS_HEIGHT_M, CLASSES, VEHICLE_DIMS_M, class_by_length, classify_size


def test_size_rule_names_each_class_at_its_typical_size() -> None:
    # A typical car, truck and motorcycle are classed as such; a bus is a truck by size.
    # (The van prior, 5.3 m, lies under the rule's 5.4 m car bound: the rule names vans
    # from 5.4 m, the length of the longest common cars.)
    expected = {"car": "car", "truck": "truck", "motorcycle": "motorcycle", "bus": "truck"}
    for c in CLASSES:
        if c.name in expected:
            assert classify_size(c.length_m, c.width_m) == expected[c.name], c


def test_size_rule_bounds_and_missing_sizes() -> None:
    assert classify_size(2.9, 1.2) == "motorcycle" and classify_size(2.9, 1.5) == "car"
    assert classify_size(2.5) == "motorcycle"  # width unknown
    assert classify_size(5.39, 1.8) == "car" and classify_size(5.4, 1.8) == "van"
    assert classify_size(7.49, 2.0) == "van" and classify_size(7.5, 2.0) == "truck"
    assert classify_size(float("nan"), 2.0) == "unknown"


def test_detector_priors_and_heights_come_from_the_same_table(monkeypatch: pytest.MonkeyPatch) -> None:
    # The oblique silhouettes' prior by footprint length, named by hand from the size
    # rule's bounds (a car below 5.4 m, a van below 7.5 m, a truck from there), on both
    # sides of each bound.
    named = {4.0: "car", 5.39: "car", 5.4: "van", 7.49: "van", 7.5: "truck", 15.0: "truck"}
    for length, name in named.items():
        assert class_dims(length) == VEHICLE_DIMS_M[name], length
    # By length alone it names the class the size rule names for a vehicle of a car's width.
    for length in np.arange(0.5, 20.0, 0.05):
        assert class_by_length(length) == classify_size(length, 1.8), length
    # The parallax heights are the table's heights.
    for c in CLASSES:
        assert CLASS_HEIGHT_M[c.name] == VEHICLE_DIMS_M[c.name][2]
    assert np.isclose(VEHICLE_DIMS_M["van"][2], 2.2)
    # One table, not a copy of it: a change to the table is the detector's prior.
    monkeypatch.setitem(VEHICLE_DIMS_M, "van", (6.0, 2.1, 2.6))
    assert class_dims(6.0) == (6.0, 2.1, 2.6)
