"""Streamed video decoding with PyAV.

Frames are decoded one at a time (with FFmpeg frame threads) and handed on
as BGR arrays; a video is never held in memory as a whole.

Example:
    >>> info = probe("flight.mp4")  # doctest: +SKIP
    >>> for index, frame in iter_frames("flight.mp4", start=0, stop=10):  # doctest: +SKIP
    ...     print(index, frame.shape)
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path

import av
import numpy as np

from dtdata.errors import InputError

__all__ = ["VideoInfo", "probe", "iter_frames"]


@dataclass(frozen=True)
class VideoInfo:
    """What a video file holds.

    Attributes:
        path: The file.
        width, height: Frame size in pixels.
        fps: Frames per second (the stream's average rate).
        num_frames: Frame count from the container (may be 0 if unknown).
        codec: Codec name, e.g. ``h264``.
    """

    path: Path
    width: int
    height: int
    fps: float
    num_frames: int
    codec: str

    @property
    def duration(self) -> float:
        """Length in seconds, from the frame count and rate."""
        return self.num_frames / self.fps if self.fps else 0.0


def _open(path: Path) -> av.container.InputContainer:
    if not path.exists():
        raise InputError(f"{path}: video file not found")
    if not path.is_file():
        raise InputError(f"{path}: not a file; expected a video file")
    try:
        container = av.open(str(path), mode="r")
    except (av.error.FFmpegError, OSError) as exc:
        raise InputError(f"{path}: cannot read video: {exc}") from None
    if not container.streams.video:
        container.close()
        raise InputError(f"{path}: no video stream in the file")
    return container


def probe(path: str | Path) -> VideoInfo:
    """Read a video's size, rate and frame count without decoding it all.

    Raises:
        InputError: The file is missing, unreadable or holds no video stream.
    """
    path = Path(path)
    container = _open(path)
    try:
        stream = container.streams.video[0]
        rate = stream.average_rate or stream.guessed_rate or Fraction(0)
        fps = float(rate)
        num = int(stream.frames or 0)
        if num == 0 and stream.duration and stream.time_base and fps:
            num = int(round(float(stream.duration * stream.time_base) * fps))
        width, height = stream.codec_context.width, stream.codec_context.height
        codec = stream.codec_context.name
        # Decode one frame so that a truncated or corrupt file fails here.
        try:
            next(container.decode(stream))
        except (StopIteration, av.error.FFmpegError) as exc:
            raise InputError(f"{path}: video holds no decodable frame ({exc})") from None
    finally:
        container.close()
    if fps <= 0 or width <= 0 or height <= 0:
        raise InputError(f"{path}: video has no usable frame rate or size")
    return VideoInfo(path=path, width=width, height=height, fps=fps, num_frames=num, codec=codec)


def iter_frames(
    path: str | Path, start: int = 0, stop: int | None = None, threads: bool = True
) -> Iterator[tuple[int, np.ndarray]]:
    """Yield ``(frame index, BGR uint8 array)`` for frames ``start <= i < stop``.

    Frame indices count decoded frames from the start of the file, so they
    are exact whatever the container's timestamps say.

    Raises:
        InputError: The file cannot be opened, or decoding fails part way.
    """
    path = Path(path)
    container = _open(path)
    try:
        stream = container.streams.video[0]
        if threads:
            stream.thread_type = "AUTO"
        index = -1
        try:
            for frame in container.decode(stream):
                index += 1
                if index < start:
                    continue
                if stop is not None and index >= stop:
                    break
                yield index, frame.to_ndarray(format="bgr24")
        except av.error.FFmpegError as exc:
            raise InputError(f"{path}: decoding failed after frame {index}: {exc}") from None
    finally:
        container.close()
