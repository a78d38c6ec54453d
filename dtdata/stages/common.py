"""What every stage runner shares: the progress callback and the stage timer."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

#: ``progress(flight id, stage, done, total)``; total is 0 when unknown.
Progress = Callable[[str, str, int, int], None]


def noop(flight: str, stage: str, done: int, total: int) -> None:
    """A progress callback that ignores its calls."""
    return None


@dataclass
class Timer:
    """Seconds spent per stage of one flight, summed over calls of :meth:`add`."""

    timings: dict[str, float] = field(default_factory=dict)

    def add(self, stage: str, t0: float) -> None:
        """Add the time since ``t0`` (``time.perf_counter()``) to ``stage``."""
        self.timings[stage] = round(self.timings.get(stage, 0.0) + time.perf_counter() - t0, 4)

#: Frames decoded ahead of the stage that uses them (in a thread).
PREFETCH = 3
