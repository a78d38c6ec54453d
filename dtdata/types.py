"""Frozen types handed between the stages of a build.

Shapes are checked when an object is made, and messages say what was
expected, so a stage that produces a wrong array fails where it is wrong.

Example:
    >>> import numpy as np
    >>> d = Detections(frame=3, boxes=np.array([[10, 20, 30, 40.0]]), scores=np.array([0.9]))
    >>> len(d)
    1
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["Detections", "TrackedBoxes", "FrameTransform"]


def _as_array(name: str, value: object, shape: tuple[int | None, ...], dtype: type) -> np.ndarray:
    arr = np.asarray(value, dtype=dtype)
    if arr.ndim != len(shape) or any(s is not None and s != a for s, a in zip(shape, arr.shape, strict=True)):
        want = "x".join("N" if s is None else str(s) for s in shape)
        raise ValueError(f"{name}: expected an array of shape ({want}), got {arr.shape}")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class Detections:
    """Vehicle detections of one frame.

    Attributes:
        frame: 0-based frame index in the video.
        boxes: (N, 4) axis-aligned boxes ``x1, y1, x2, y2`` in pixels, pixel centres at
            integers (as in OpenCV): a box holding exactly pixels 10 to 19 spans 9.5 to 19.5.
        scores: (N,) confidence in [0, 1].
        space: ``"frame"`` (the video frame's own pixels) or ``"reference"``
            (pixels of the flight's reference frame, after stabilisation).
        oriented: Optional (N, 5) oriented boxes ``cx, cy, length, width,
            angle`` in pixels and degrees: ``length >= width``, the angle of
            the long side from the +x axis, in (-90, 90], y down.
        labels: Optional (N,) class names (``car``, ``van``, ``truck``,
            ``bus``, ``motorcycle``, ... or ``unknown``).
        blob: Optional (N,) integer id of the blob each detection was cut
            from: detections that a detector cut apart from one blob share an
            id, others have -1. Trackers do not join such parts again.
    """

    frame: int
    boxes: np.ndarray
    scores: np.ndarray
    space: str = "frame"
    oriented: np.ndarray | None = None
    labels: np.ndarray | None = None
    blob: np.ndarray | None = None

    def __post_init__(self) -> None:
        boxes = _as_array("Detections.boxes", self.boxes, (None, 4), np.float64)
        n = len(boxes)
        scores = _as_array("Detections.scores", self.scores, (n,), np.float64)
        if self.space not in ("frame", "reference"):
            raise ValueError(f"Detections.space: expected 'frame' or 'reference', got {self.space!r}")
        object.__setattr__(self, "boxes", boxes)
        object.__setattr__(self, "scores", scores)
        if self.oriented is not None:
            object.__setattr__(
                self, "oriented", _as_array("Detections.oriented", self.oriented, (n, 5), np.float64)
            )
        if self.labels is not None:
            object.__setattr__(self, "labels", _as_array("Detections.labels", self.labels, (n,), object))
        if self.blob is not None:
            object.__setattr__(self, "blob", _as_array("Detections.blob", self.blob, (n,), np.int64))

    def select(self, keep: np.ndarray) -> Detections:
        """The detections picked by a boolean mask or index array, other fields alike."""
        return Detections(
            frame=self.frame,
            boxes=self.boxes[keep],
            scores=self.scores[keep],
            space=self.space,
            oriented=None if self.oriented is None else self.oriented[keep],
            labels=None if self.labels is None else self.labels[keep],
            blob=None if self.blob is None else self.blob[keep],
        )

    def __len__(self) -> int:
        return len(self.boxes)

    @classmethod
    def empty(cls, frame: int, space: str = "frame") -> Detections:
        """No detections in ``frame``."""
        return cls(frame=frame, boxes=np.zeros((0, 4)), scores=np.zeros(0), space=space)


@dataclass(frozen=True)
class FrameTransform:
    """Registration of one frame to the reference frame.

    Attributes:
        frame: 0-based frame index.
        H: 3x3 homography mapping this frame's pixels to reference pixels.
        inliers: Feature matches that agree with ``H``.
        error_px: Median reprojection error of the inliers, in full-resolution pixels.
        ok: False when the registration could not be trusted (then ``H`` is
            the last good transform).
        coverage: Share of the frame inside the convex hull of the inliers
            (0 to 1; NaN when not measured).
        anchor: Frame index of the image the frame was registered to (the
            reference or a keyframe); -1 when the registration failed.
    """

    frame: int
    H: np.ndarray
    inliers: int
    error_px: float
    ok: bool = True
    coverage: float = float("nan")
    anchor: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "H", _as_array("FrameTransform.H", self.H, (3, 3), np.float64))


@dataclass(frozen=True)
class TrackedBoxes:
    """Tracker output: one row per (track, frame) with a detection behind it.

    Attributes:
        frame: (M,) frame indices.
        track_id: (M,) track ids, starting at 1 for every recording.
        boxes_ref: (M, 4) boxes ``x1, y1, x2, y2`` in reference pixels.
        boxes_frame: (M, 4) the same boxes in each frame's own pixels.
        scores: (M,) detection confidence.
    """

    frame: np.ndarray
    track_id: np.ndarray
    boxes_ref: np.ndarray
    boxes_frame: np.ndarray
    scores: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def __post_init__(self) -> None:
        frame = _as_array("TrackedBoxes.frame", self.frame, (None,), np.int64)
        m = len(frame)
        object.__setattr__(self, "frame", frame)
        object.__setattr__(
            self, "track_id", _as_array("TrackedBoxes.track_id", self.track_id, (m,), np.int64)
        )
        object.__setattr__(
            self, "boxes_ref", _as_array("TrackedBoxes.boxes_ref", self.boxes_ref, (m, 4), np.float64)
        )
        object.__setattr__(
            self,
            "boxes_frame",
            _as_array("TrackedBoxes.boxes_frame", self.boxes_frame, (m, 4), np.float64),
        )
        scores = self.scores if len(self.scores) == m else np.ones(m)
        object.__setattr__(self, "scores", _as_array("TrackedBoxes.scores", scores, (m,), np.float64))

    def __len__(self) -> int:
        return len(self.frame)
