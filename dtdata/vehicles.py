"""The one table of vehicle classes and sizes, and the rule that names a class from a size.

Every stage that needs a vehicle's typical size or its class by size reads
it here: the motion detector (labels, silhouettes of oblique views), the
footprint fit (class priors), the parallax correction (heights), the tables
(``class``) and the annotated video.

A size alone does not tell a bus from a truck (a 12 m bus and a 12 m truck
have the same footprint), so the size rule never names ``bus``; a bus comes
only from a detector that sees appearance (an ONNX model) or from the
oblique footprint fit, which weighs each class's height.

Example:
    >>> classify_size(4.5, 1.8), classify_size(6.0, 2.0), classify_size(12.0, 2.5)
    ('car', 'van', 'truck')
    >>> VEHICLE_DIMS_M["van"]
    (5.3, 2.0, 2.2)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = [
    "VehicleClass",
    "CLASSES",
    "VEHICLE_DIMS_M",
    "CLASS_HEIGHT_M",
    "MAX_VEHICLE_LENGTH_M",
    "classify_size",
    "class_by_length",
]


@dataclass(frozen=True)
class VehicleClass:
    """A vehicle class with its typical size in metres."""

    name: str
    length_m: float
    width_m: float
    height_m: float


#: Typical sizes (m): the priors of the footprint fit and the silhouettes of oblique views.
CLASSES: tuple[VehicleClass, ...] = (
    VehicleClass("car", 4.5, 1.8, 1.5),
    VehicleClass("van", 5.3, 2.0, 2.2),
    VehicleClass("truck", 12.0, 2.5, 3.5),
    VehicleClass("bus", 12.2, 2.55, 3.2),
    VehicleClass("motorcycle", 2.1, 0.8, 1.4),
    VehicleClass("unknown", 4.5, 1.8, 1.5),
)

#: ``class -> (length, width, height)`` in metres.
VEHICLE_DIMS_M: dict[str, tuple[float, float, float]] = {c.name: (c.length_m, c.width_m, c.height_m) for c in CLASSES}

#: Typical height (m) by class, also of the other road users an ONNX model may label.
CLASS_HEIGHT_M: dict[str, float] = {c.name: c.height_m for c in CLASSES} | {"bicycle": 1.6, "person": 1.7}

#: The longest road vehicle (m): a longer blob or footprint holds several.
MAX_VEHICLE_LENGTH_M = 18.0

# Upper bounds (m) of the size rule: a motorcycle is shorter and narrower than
# these, a car shorter than CAR_MAX, a van shorter than VAN_MAX; longer is a truck.
MOTORCYCLE_MAX_LENGTH_M = 3.0
MOTORCYCLE_MAX_WIDTH_M = 1.3
CAR_MAX_LENGTH_M = 5.4
VAN_MAX_LENGTH_M = 7.5


def classify_size(length_m: float, width_m: float = math.nan) -> str:
    """Vehicle class from its footprint on the ground (metres).

    Motorcycle: shorter than 3 m and narrower than 1.3 m (or of unknown
    width); car: up to 5.4 m; van: up to 7.5 m; truck: longer. ``unknown``
    without a finite length.
    """
    if not math.isfinite(length_m):
        return "unknown"
    if length_m < MOTORCYCLE_MAX_LENGTH_M and (not math.isfinite(width_m) or width_m < MOTORCYCLE_MAX_WIDTH_M):
        return "motorcycle"
    return class_by_length(length_m)


def class_by_length(length_m: float) -> str:
    """Car, van or truck by footprint length alone (for a prior where the width is not measured)."""
    if length_m < CAR_MAX_LENGTH_M:
        return "car"
    if length_m < VAN_MAX_LENGTH_M:
        return "van"
    return "truck"
