"""Streamed video decoding with PyAV.

Frames are decoded one at a time (with FFmpeg frame threads) and handed on
as BGR arrays; a video is never held in memory as a whole. Where only a
reduced picture is needed, :func:`iter_frame_views` scales the decoded
frame in libswscale (straight from the codec's YUV), which costs a small
part of a full-resolution BGR conversion, and can decode ahead in a
thread while the caller works on the previous frame.

Example:
    >>> info = probe("flight.mp4")  # doctest: +SKIP
    >>> for index, frame in iter_frames("flight.mp4", start=0, stop=10):  # doctest: +SKIP
    ...     print(index, frame.shape)
"""

from __future__ import annotations

import itertools
import queue
import threading
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path
from typing import Any

import av
import numpy as np

from dtdata.errors import InputError

__all__ = ["VideoInfo", "View", "probe", "iter_frames", "iter_frame_views", "iter_sparse_frames", "to_view", "prefetch"]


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


def _stream_info(path: Path, stream: av.video.stream.VideoStream) -> VideoInfo:
    """Size, rate and frame count of an open video stream.

    Raises:
        InputError: The stream has no usable frame rate or size.
    """
    rate = stream.average_rate or stream.guessed_rate or Fraction(0)
    fps = float(rate)
    num = int(stream.frames or 0)
    if num == 0 and stream.duration and stream.time_base and fps:
        num = int(round(float(stream.duration * stream.time_base) * fps))
    width, height = stream.codec_context.width, stream.codec_context.height
    if fps <= 0 or width <= 0 or height <= 0:
        raise InputError(f"{path}: video has no usable frame rate or size")
    return VideoInfo(path=path, width=width, height=height, fps=fps, num_frames=num, codec=stream.codec_context.name)


def probe(path: str | Path) -> VideoInfo:
    """Read a video's size, rate and frame count without decoding it all.

    Raises:
        InputError: The file is missing, unreadable or holds no video stream.
    """
    path = Path(path)
    container = _open(path)
    try:
        stream = container.streams.video[0]
        info = _stream_info(path, stream)
        # Decode one frame so that a truncated or corrupt file fails here.
        try:
            next(container.decode(stream))
        except (StopIteration, av.error.FFmpegError) as exc:
            raise InputError(f"{path}: video holds no decodable frame ({exc})") from None
    finally:
        container.close()
    return info


def _decoded(
    path: str | Path, start: int, stop: int | None, threads: bool = True, skip: str | None = None
) -> Iterator[tuple[int, av.VideoFrame]]:
    """Yield ``(frame index, decoded frame)`` for frames ``start <= i < stop``.

    Indices count decoded frames; with ``skip`` (the codec's ``skip_frame``,
    see :func:`iter_sparse_frames`) they come from each frame's timestamp
    instead, and frames without one are left out.

    Raises:
        InputError: The file cannot be opened, or decoding fails part way.
    """
    path = Path(path)
    container = _open(path)
    try:
        stream = container.streams.video[0]
        if threads:
            stream.thread_type = "AUTO"
        index_of = _counted() if skip is None else _timed(stream, skip)
        index = -1
        try:
            for frame in container.decode(stream):
                i = index_of(frame)
                if i is None:
                    continue
                index = i
                if index < start:
                    continue
                if stop is not None and index >= stop:
                    break
                yield index, frame
        except av.error.FFmpegError as exc:
            raise InputError(f"{path}: decoding failed after frame {index}: {exc}") from None
    finally:
        container.close()


def _counted() -> Callable[[av.VideoFrame], int | None]:
    """Frame indices that count the decoded frames."""
    count = itertools.count()
    return lambda frame: next(count)


def _timed(stream: Any, skip: str) -> Callable[[av.VideoFrame], int | None]:
    """Frame indices from timestamps and the frame rate, for a stream that skips frames (``skip_frame``)."""
    stream.codec_context.skip_frame = skip
    rate = stream.average_rate or stream.guessed_rate
    tb = stream.time_base
    t0 = stream.start_time

    def index_of(frame: av.VideoFrame) -> int | None:
        nonlocal t0
        if frame.pts is None or not rate or tb is None:
            return None
        if t0 is None:
            t0 = frame.pts
        return int(round(float((frame.pts - t0) * tb * rate)))

    return index_of


def iter_frames(
    path: str | Path, start: int = 0, stop: int | None = None, threads: bool = True
) -> Iterator[tuple[int, np.ndarray]]:
    """Yield ``(frame index, BGR uint8 array)`` for frames ``start <= i < stop``.

    Frame indices count decoded frames from the start of the file, so they
    are exact whatever the container's timestamps say.

    Raises:
        InputError: The file cannot be opened, or decoding fails part way.
    """
    for index, frame in _decoded(path, start, stop, threads):
        yield index, frame.to_ndarray(format="bgr24")


@dataclass(frozen=True)
class View:
    """A picture to make of every decoded frame.

    Attributes:
        width, height: Its size in pixels (the frame's own size: no scaling).
        format: ``bgr24`` (H, W, 3) or ``gray`` (H, W), uint8.
        when: Optional ``when(frame index)``; frames it refuses get ``None``
            for this view (nothing is converted).
    """

    width: int
    height: int
    format: str = "bgr24"
    when: Callable[[int], bool] | None = None


def iter_frame_views(
    path: str | Path, views: Sequence[View], start: int = 0, stop: int | None = None
) -> Iterator[tuple[int, list[np.ndarray | None]]]:
    """Yield ``(frame index, [one array per view])`` for frames ``start <= i < stop``.

    Each view is made by libswscale from the decoded frame (area
    interpolation when it is reduced), never through a full-resolution BGR
    copy. Frame indices count decoded frames as in :func:`iter_frames`.

    Raises:
        InputError: The file cannot be opened, or decoding fails part way.
    """
    for index, frame in _decoded(path, start, stop):
        yield index, [None if v.when is not None and not v.when(index) else to_view(frame, v) for v in views]


def to_view(frame: av.VideoFrame, view: View) -> np.ndarray:
    """One decoded frame as the array of a view (scaled by libswscale when the size differs)."""
    if (view.width, view.height) == (frame.width, frame.height):
        return frame.to_ndarray(format=view.format)
    return frame.to_ndarray(width=view.width, height=view.height, format=view.format, interpolation="AREA")


#: ``skip_frame`` levels of :func:`iter_sparse_frames`, sparsest first: only
#: intra and predicted frames (B-frames skipped), only reference frames, all.
SKIP_LEVELS = ("BIDIR", "NONREF", "DEFAULT")


def iter_sparse_frames(
    path: str | Path, start: int = 0, stop: int | None = None, skip: str = "BIDIR"
) -> Iterator[tuple[int, av.VideoFrame]]:
    """Yield ``(frame index, decoded frame)`` for the frames the codec decodes with ``skip_frame=skip``.

    Skipping frames that no other frame refers to (``NONREF``) or all
    B-frames (``BIDIR``) cuts the decoding work to a half or a third in
    typical H.264 (the frames kept are every second or fourth); ``DEFAULT``
    decodes every frame. The index of a frame is worked out from its
    timestamp and the stream's frame rate (exact for constant-rate video);
    frames without a timestamp are left out.

    Raises:
        InputError: The file cannot be opened, or decoding fails part way.
    """
    yield from _decoded(path, start, stop, skip=skip)


_DONE = object()


def prefetch(items: Iterator, depth: int = 3) -> Iterator:
    """Run an iterator in a thread, at most ``depth`` items ahead of the caller.

    Decoding and scaling release the GIL, so the next frame is decoded while
    the caller works on this one; memory stays bounded by ``depth`` items.
    An exception in the iterator is raised in the caller. Closing the
    returned generator (or dropping it) stops the thread.
    """
    q: queue.Queue = queue.Queue(maxsize=max(1, depth))
    stop = threading.Event()

    def work() -> None:
        try:
            for item in items:
                while not stop.is_set():
                    try:
                        q.put((item, None), timeout=0.1)
                        break
                    except queue.Full:
                        continue
                if stop.is_set():
                    break
        except BaseException as exc:  # handed to the caller
            q.put((_DONE, exc))
            return
        finally:
            close = getattr(items, "close", None)
            if close is not None and stop.is_set():
                close()
        q.put((_DONE, None))

    thread = threading.Thread(target=work, name="dtdata-decode", daemon=True)
    thread.start()
    try:
        while True:
            item, exc = q.get()
            if item is _DONE:
                if exc is not None:
                    raise exc
                return
            yield item
    finally:
        stop.set()
        while thread.is_alive():
            try:
                q.get(timeout=0.1)
            except queue.Empty:
                pass
        thread.join()
