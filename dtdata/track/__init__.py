"""Multi-object trackers over per-frame detections, chosen by name.

``sort``, ``bytetrack``, ``deepsort`` and ``ocsort`` share one interface
(:class:`dtdata.track.base.Tracker`: ``update(detections, image=None)``
returns ``(frame, id, box, score)`` rows) and one life cycle; see
``docs/recipe.md`` for their parameters and trade-offs.

Example:
    >>> from dtdata.track import make_tracker
    >>> make_tracker("sort").name
    'sort'
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

if TYPE_CHECKING:
    import numpy as np

    from dtdata.types import Detections

__all__ = ["MultiTracker", "make_tracker"]


@runtime_checkable
class MultiTracker(Protocol):
    """What the build asks of a tracker (:class:`dtdata.track.base.Tracker` implements it)."""

    #: Registry name.
    name: str

    def update(self, detections: Detections, image: np.ndarray | None = None) -> list[tuple[int, int, np.ndarray, float]]:
        """Take one frame's detections; return the rows ``(frame, id, box, score)`` now known."""
        ...


def make_tracker(name: str, params: Mapping[str, Any] | None = None, to_ground: Any = None) -> MultiTracker:
    """A new tracker (fresh ids) by registry name, with recipe parameters.

    Args:
        name: ``sort``, ``bytetrack``, ``deepsort`` or ``ocsort`` (or a plugin name).
        params: Parameters; those a tracker does not use are ignored, so a
            whole ``tracker`` recipe block can be passed.
        to_ground: Reference pixels -> ground metres, for ``gate_m``.

    Raises:
        RecipeError: Unknown name ("unknown tracker 'x'; available: ...").
    """
    from dtdata.registry import resolve

    cls = resolve("tracker", name)
    p = {k: v for k, v in dict(params or {}).items() if k != "name"}
    if hasattr(cls, "from_params"):
        return cls.from_params(p, to_ground=to_ground)
    return cls(**p)
