"""H.264 video writing with PyAV, frame by frame."""

from __future__ import annotations

from fractions import Fraction
from pathlib import Path
from types import TracebackType

import av
import numpy as np


class VideoWriter:
    """Encodes BGR frames to an H.264 (libx264, yuv420p) MP4 file.

    Args:
        path: Output file; the container is MP4 whatever the file name.
        resolution: ``(width, height)`` of every frame.
        fps: Frame rate.
        crf: x264 constant rate factor.
        preset: x264 speed preset.

    Example:
        >>> import numpy as np, tempfile, pathlib
        >>> out = pathlib.Path(tempfile.mkdtemp()) / "clip.mp4"
        >>> with VideoWriter(out, (64, 64), 10.0) as vw:
        ...     vw.write(np.zeros((64, 64, 3), np.uint8))
        >>> vw.frames
        1
    """

    def __init__(
        self,
        path: str | Path,
        resolution: tuple[int, int],
        fps: float,
        crf: int = 18,
        preset: str = "veryfast",
    ):
        self.path = Path(path)
        self.resolution = resolution
        self.frames = 0
        self._container = av.open(str(self.path), mode="w", format="mp4")
        rate = Fraction(fps).limit_denominator(1001)
        self._stream = self._container.add_stream("libx264", rate=rate)
        self._stream.width, self._stream.height = resolution
        self._stream.pix_fmt = "yuv420p"
        self._stream.options = {"crf": str(crf), "preset": preset}

    def write(self, frame_bgr: np.ndarray) -> None:
        """Encode one BGR uint8 frame of the writer's size."""
        frame = av.VideoFrame.from_ndarray(frame_bgr, format="bgr24")
        for packet in self._stream.encode(frame):
            self._container.mux(packet)
        self.frames += 1

    def close(self) -> None:
        """Flush the encoder and close the file."""
        if self._container is None:
            return
        try:
            for packet in self._stream.encode(None):
                self._container.mux(packet)
        finally:
            self._container.close()
            self._container = None

    def __enter__(self) -> VideoWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if exc_type is None:
            self.close()
        elif self._container is not None:
            self._container.close()
            self._container = None
