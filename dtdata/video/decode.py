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

import dataclasses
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

__all__ = ["VideoInfo", "View", "probe", "truncated_message", "iter_frames", "iter_frame_views", "iter_sparse_frames", "to_view", "prefetch"]


@dataclass(frozen=True)
class VideoInfo:
    """What a video file holds.

    Attributes:
        path: The file.
        width, height: Frame size in pixels.
        fps: Frames per second (the stream's average rate).
        num_frames: Frame count from the container (may be 0 if unknown).
        codec: Codec name, e.g. ``h264``.
        readable_frames: Where the file holds fewer frames than its container
            declares (cut short or corrupt), how many decode from its start;
            None when it reaches its declared end (see :func:`probe`).
    """

    path: Path
    width: int
    height: int
    fps: float
    num_frames: int
    codec: str
    readable_frames: int | None = None

    @property
    def duration(self) -> float:
        """Length in seconds, from the frame count and rate."""
        return self.num_frames / self.fps if self.fps else 0.0


#: Leading bytes of the containers a video comes in (ISO BMFF boxes of MP4/MOV; Matroska/WebM; AVI; MPEG-PS; FLV).
_BOXES = (b"ftyp", b"moov", b"mdat", b"free", b"wide", b"skip", b"pnot", b"uuid")
_MAGIC = (b"\x1aE\xdf\xa3", b"RIFF", b"\x00\x00\x01\xba", b"FLV", b"\x00\x00\x00\x01", b"\x00\x00\x01")


def _looks_like_video(head: bytes) -> bool:
    """Whether the first bytes of a file start a video container (or a raw H.264/H.265 stream)."""
    if len(head) >= 8 and head[4:8] in _BOXES:
        return True
    if len(head) > 188 and head[0] == 0x47 and head[188] == 0x47:  # MPEG transport stream
        return True
    return head.startswith(_MAGIC)


def _mp4_cut_box(path: Path, size: int) -> str | None:
    """The top-level MP4 box that runs past the end of the file, or ``"moov"`` when the index box is missing.

    None when the boxes are whole and the index is there (or the file is no MP4).
    """
    seen = []
    with path.open("rb") as fh:
        pos = 0
        while pos + 8 <= size:
            fh.seek(pos)
            head = fh.read(16)
            length, kind = int.from_bytes(head[:4], "big"), head[4:8]
            if length == 1 and len(head) >= 16:
                length = int.from_bytes(head[8:16], "big")
            elif length == 0:
                length = size - pos
            if length < 8 or not kind.isalnum() and kind not in (b"free", b"skip"):
                return None
            seen.append(kind)
            if pos + length > size:
                return kind.decode("latin-1")
            pos += length
    return None if b"moov" in seen else "moov"


def _unreadable(path: Path, exc: Exception) -> InputError:
    """What a file that FFmpeg cannot open is: empty, not a video, or a video cut short or corrupt."""
    size = path.stat().st_size
    if size == 0:
        return InputError(f"{path}: an empty file (0 bytes); expected a video file (MP4, MOV, MKV, ...)")
    with path.open("rb") as fh:
        head = fh.read(512)
    if not _looks_like_video(head):
        text = all(32 <= b < 127 or b in (9, 10, 13) for b in head[:256])
        what = "it holds text" if text else "its first bytes are no video container format"
        return InputError(f"{path}: not a video ({what}); expected a video file (MP4, MOV, MKV, ...)")
    if head[4:8] in _BOXES:
        box = _mp4_cut_box(path, size)
        if box is not None:
            where = "before its index (moov box)" if box in ("moov", "mdat") else f"inside its {box!r} box"
            return InputError(
                f"{path}: no readable video stream: the file ends after {size} bytes, {where} "
                "(cut short while it was copied or recorded?); copy it again"
            )
    reason = str(exc).split(":")[0].split("] ")[-1].strip() or type(exc).__name__
    return InputError(f"{path}: no readable video stream (truncated or corrupt: {reason.lower()})")


def _open(path: Path) -> av.container.InputContainer:
    if not path.exists():
        raise InputError(f"{path}: video file not found")
    if not path.is_file():
        raise InputError(f"{path}: not a file; expected a video file")
    try:
        container = av.open(str(path), mode="r")
    except av.error.FFmpegError as exc:
        raise _unreadable(path, exc) from None
    except OSError as exc:
        raise InputError(f"{path}: cannot read video: {exc.strerror or exc}") from None
    if not container.streams.video:
        container.close()
        raise InputError(f"{path}: no video stream in the file (audio or data only?); expected a video file")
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

    The first frame is decoded, and the last one the container declares is
    looked up (a seek, and the packets of one group of pictures): a file cut
    short gets ``readable_frames``, the number of frames that decode from
    its start. Only such a file is read further, without decoding but the
    group of pictures where it breaks off.

    Raises:
        InputError: The file is missing, empty, no video, or holds no
            decodable frame.
    """
    path = Path(path)
    container = _open(path)
    try:
        stream = container.streams.video[0]
        info = _stream_info(path, stream)
        # Decode one frame so that a file with nothing readable fails here.
        try:
            next(container.decode(stream))
        except (StopIteration, av.error.FFmpegError):
            raise InputError(
                f"{path}: no readable video stream: not even its first frame decodes (truncated or corrupt)"
            ) from None
    finally:
        container.close()
    readable = _readable_frames(path, info)
    return info if readable is None else dataclasses.replace(info, readable_frames=readable)


def truncated_message(path: Path, decoded: int, declared: int, fps: float) -> str:
    """``video.mp4: decoding stopped at frame 32 of 90 (truncated or corrupt); ...``."""
    return (
        f"{path}: decoding stopped at frame {decoded} of {declared} (truncated or corrupt); "
        f"the first {decoded / fps:.2f} s are readable" if fps else
        f"{path}: decoding stopped at frame {decoded} of {declared} (truncated or corrupt)"
    )


def _readable_frames(path: Path, info: VideoInfo) -> int | None:
    """Frames that decode from the start of a file that breaks off before its declared end.

    None where it reaches its end, or where that cannot be told (a stream
    without timestamps or one that cannot seek).
    """
    n = info.num_frames
    if n <= 2:
        return None
    try:
        container = av.open(str(path), mode="r")
    except av.error.FFmpegError:
        return None
    try:
        return _count_readable(container, n, info.fps)
    except av.error.FFmpegError:
        return None
    finally:
        container.close()


def _count_readable(container: av.container.InputContainer, n: int, fps: float) -> int | None:
    stream = container.streams.video[0]
    tb = stream.time_base
    if tb is None:
        return None
    t0 = stream.start_time or 0

    def index(pts: int) -> int:
        return int(round(float((pts - t0) * tb) * fps))

    def whole(packets: Iterator[av.Packet]) -> Iterator[av.Packet]:
        """Packets read whole (a packet cut by the end of the file is flagged corrupt)."""
        try:
            for pk in packets:
                if pk.size and pk.pts is not None and not pk.is_corrupt:
                    yield pk
        except av.error.FFmpegError:
            return

    # Cheap for a whole file: seek to the last group of pictures and read its packets.
    try:
        container.seek(t0 + int((n - 1) / fps / tb), stream=stream, backward=True, any_frame=False)
        tail = [index(pk.pts) for pk in whole(container.demux(stream))]
    except av.error.FFmpegError:
        tail = []
    if tail and max(tail) >= n - 2:
        return None
    # Broken off: count the packets read whole (no decoding) ...
    container.seek(t0, stream=stream, backward=True, any_frame=False)
    count, keys = 0, [0]
    for pk in whole(container.demux(stream)):
        count += 1
        if pk.is_keyframe:
            keys.append(index(pk.pts))
    if count >= n - 1:
        return None
    # ... and decode the group of pictures where it breaks off: frames that
    # refer to a missing one do not decode either.
    key = max(k for k in keys if k <= max(count - 1, 0))
    container.seek(t0 + int(key / fps / tb), stream=stream, backward=True, any_frame=False)
    decoded = 0
    try:
        for frame in container.decode(stream):
            if frame.pts is not None and index(frame.pts) >= key:
                decoded += 1
    except av.error.FFmpegError:
        pass
    return min(key + decoded, count)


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
        declared = int(stream.frames or 0)
        fps = float(stream.average_rate or stream.guessed_rate or 0)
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
            else:
                # Decoding ended by itself: a file that holds fewer frames than
                # its container declares was cut short (one frame is tolerated).
                want = declared if stop is None else min(stop, declared)
                if skip is None and declared and index + 1 < want - 1:
                    raise InputError(truncated_message(path, index + 1, declared, fps))
        except av.error.FFmpegError as exc:
            reason = str(exc).split("] ")[-1].split(":")[0]
            raise InputError(
                f"{truncated_message(path, index + 1, declared or index + 1, fps)} ({reason.lower()})"
            ) from None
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
