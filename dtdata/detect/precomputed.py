"""Detections computed elsewhere (on a GPU, by another tool), read from a file.

The file detector serves the boxes of each frame from a MOTChallenge,
VisDrone-MOT, YOLO per-frame, CVAT for video 1.1 or CVAT MOT 1.1 file (see
:mod:`dtdata.formats.detections` and :mod:`dtdata.formats.cvat`). Boxes are
in the video frame's own pixels unless ``space="reference"``; the pipeline
maps frame boxes into reference pixels with each frame's registration.

Example:
    >>> det = FileDetector("dets.txt", "mot", frame_size=(3840, 2160))  # doctest: +SKIP
    >>> det.detect(None, index=0)  # doctest: +SKIP
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dtdata.formats.detections import BoxRows, read_boxes
from dtdata.types import Detections

__all__ = ["FileDetector"]


class FileDetector:
    """Serves imported detections frame by frame.

    Args:
        path: The detections file (or folder, for YOLO per-frame files).
        fmt: ``mot``, ``visdrone``, ``yolo``, ``cvat-video`` or ``cvat-mot``.
        frame_size: ``(width, height)`` of the video, px (YOLO boxes are normalised).
        space: ``"frame"`` (boxes in each video frame's pixels) or ``"reference"``.
        class_names: Numeric class -> name for ``mot`` and ``yolo``.

    Raises:
        InputError: The file is missing or has a malformed row (named by line).
    """

    def __init__(
        self,
        path: str | Path,
        fmt: str,
        frame_size: tuple[int, int] | None = None,
        space: str = "frame",
        class_names: dict[int, str] | None = None,
    ) -> None:
        self.rows: BoxRows = read_boxes(path, fmt, frame_size, class_names)
        self.space = space
        self._index = self.rows.by_frame()

    def detect(self, frame: np.ndarray | None, index: int, valid: np.ndarray | None = None) -> Detections:
        """The boxes of frame ``index`` (the image is not looked at)."""
        return self.rows.detections(index, self._index.get(index), space=self.space)
