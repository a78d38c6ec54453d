"""Detectors: frames in reference pixels in, :class:`~dtdata.types.Detections` out.

Every detector implements :class:`Detector` and is built by name through
the registry (:data:`dtdata.registry.PLUGINS`, kind ``"detector"``):
``motion`` (the built-in, weight-free motion detector, :mod:`dtdata.detect.motion`),
``onnx`` (a model file, :mod:`dtdata.detect.onnx`) and ``file``
(imported detections, :mod:`dtdata.detect.precomputed`). A new detector is a
new module and a registry entry. Detections of a flight can be cached
(:mod:`dtdata.detect.cache`) and scored against truth (:mod:`dtdata.detect.metrics`).

Example:
    >>> from dtdata.registry import resolve
    >>> resolve("detector", "motion").__name__
    'MotionDetector'
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol, runtime_checkable

if TYPE_CHECKING:
    import numpy as np

    from dtdata.types import Detections

__all__ = ["Detector"]


@runtime_checkable
class Detector(Protocol):
    """What the build asks of a detector."""

    def detect(self, frame_ref: np.ndarray | None, index: int, valid: np.ndarray | None = None) -> Detections:
        """Detections of frame ``index``.

        Args:
            frame_ref: The frame warped into the reference frame (BGR uint8;
                None for detectors that read their boxes from a file).
            index: The frame's index in the video.
            valid: Optional uint8 mask of the reference pixels the warped frame covers.
        """
        ...
