"""Annotated video of a recording: decode, draw, encode, one frame at a time.

:func:`render_video` reads the recording's source video (named in its
manifest, or given), draws the chosen layers on each frame of the time
window and writes H.264 (yuv420p, MP4 with the index up front) that plays
in a browser. Frames are streamed: memory stays bounded by a few frames
whatever the length of the video. The file is written under a temporary
name and moved into place only when complete.

By default the output is at most :data:`DEFAULT_MAX_WIDTH` pixels wide:
a 4K video gives a 1920x1080 preview, which renders at about half the
speed of decoding it on 2 cores, where a full-size 4K H.264 encode
manages about a quarter (docs/benchmarks.md, "Rendering"); ``scale=1``
gives the video's full size.

Three threads share the work: one decodes and scales the next frames, one
draws, one encodes and writes (FFmpeg, x264 and OpenCV release the GIL),
joined by short queues so that memory stays bounded. The decoder and
encoder each use one thread per core, and OpenCV none of its own during
a render (its thread count is restored afterwards).

Example:
    >>> render_video("build/demo/demo01", "demo01.mp4", start=0, end=4)  # doctest: +SKIP
    RenderResult(path=PosixPath('demo01.mp4'), frames=120, ...)
"""

from __future__ import annotations

import logging
import os
import queue
import threading
import time
import uuid
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path
from typing import Any

import av
import cv2
import numpy as np

from dtdata.errors import InputError, OutputError, UsageError
from dtdata.render.canvas import YuvCanvas
from dtdata.render.overlay import CLASS_COLORS, LAYERS, FrameShapes, Overlay
from dtdata.render.recording import Recording, open_recording
from dtdata.video.decode import VideoInfo, _open, _stream_info, prefetch

__all__ = [
    "render_video",
    "RenderResult",
    "DEFAULT_LAYERS",
    "DEFAULT_MAX_WIDTH",
    "output_size",
    "parse_layers",
    "draw_shapes",
    "scaled_frames",
    "yuv_planes",
]

log = logging.getLogger(__name__)

#: Layers drawn unless told otherwise.
DEFAULT_LAYERS = ("boxes", "ids", "speed", "trails", "lanes", "gcps")

#: Output width limit, pixels, when no scale is given: a 4K video is drawn at 1920x1080.
DEFAULT_MAX_WIDTH = 1920

_LANE_BGR = (255, 255, 255)
_GCP_BGR = (255, 0, 255)
# Trails and lane lines are drawn through the vertices that matter to a quarter pixel.
_SIMPLIFY_PX = 0.25


@dataclass(frozen=True)
class RenderResult:
    """A finished render.

    Attributes:
        path: The MP4 file written.
        frames: Frames written.
        width, height: Output size in pixels.
        seconds: Wall time of the render.
        fps: Frames rendered per second of wall time.
    """

    path: Path
    frames: int
    width: int
    height: int
    seconds: float

    @property
    def fps(self) -> float:
        """Frames rendered per second of wall time."""
        return self.frames / self.seconds if self.seconds > 0 else 0.0


def parse_layers(text: str) -> tuple[str, ...]:
    """``"boxes,ids"`` -> ``("boxes", "ids")``; ``"all"`` gives every layer.

    Raises:
        UsageError: A layer name is unknown.
    """
    names = [n.strip() for n in text.split(",") if n.strip()]
    if names == ["all"]:
        return LAYERS
    bad = [n for n in names if n not in LAYERS]
    if bad:
        raise UsageError(f"--layers: unknown layer {bad[0]!r}; available: {', '.join(LAYERS)}, all")
    return tuple(names)


def draw_shapes(canvas: YuvCanvas, s: FrameShapes, layers: Sequence[str], scale: float) -> None:
    """Draw one frame's shapes (frame pixels, multiplied by ``scale``) on the canvas."""
    thick = max(1, int(round(canvas.width / 960)))
    font = max(0.33, canvas.width / 4200)
    if "lanes" in layers:
        canvas.polylines(s.lanes, _LANE_BGR, thick, factor=scale, simplify=_SIMPLIFY_PX)
    if "gcps" in layers:
        for (x, y), text in zip(s.gcps * scale, s.gcp_labels, strict=True):
            canvas.cross(x, y, 5 * thick, _GCP_BGR, thick)
            canvas.label(f"GCP {text}", x + 6 * thick, y - 4 * thick, font * 0.8, _GCP_BGR)
    classes = [str(c) for c in s.classes]
    colors = [CLASS_COLORS.get(c, CLASS_COLORS["unknown"]) for c in classes]
    # One drawing call per class and layer: the vehicles of a class share a colour.
    for cls in sorted(set(classes)):
        sel = [k for k, c in enumerate(classes) if c == cls]
        col = CLASS_COLORS.get(cls, CLASS_COLORS["unknown"])
        if "trails" in layers:
            canvas.polylines([s.trails[k] for k in sel], col, max(1, thick // 2 + 1), factor=scale, simplify=_SIMPLIFY_PX)
        if "boxes" in layers and len(s.boxes):
            canvas.polylines([s.boxes[k] for k in sel], col, thick, closed=True, factor=scale)
    if "bbox" in layers:
        for b in s.bboxes:
            canvas.rect(*(b * scale), (230, 230, 230), thickness=max(1, thick // 2))
    if "ids" in layers or "speed" in layers:
        for k in range(len(s.track_ids)):
            parts = []
            if "ids" in layers:
                parts.append(f"{s.track_ids[k]} {classes[k]}")
            if "speed" in layers:
                parts.append(f"{s.speeds_kmh[k]:.0f} km/h")
            if len(s.boxes):
                top = s.boxes[k] * scale
                x, y = top[:, 0].min(), top[:, 1].min() - 2
            elif len(s.trails[k]):
                x, y = s.trails[k][-1] * scale
            else:
                continue
            canvas.label(" ".join(parts), x, y, font, colors[k])


def _check_size_options(scale: float | None, max_width: int | None) -> None:
    if scale is not None and not 0.1 <= scale <= 1.0:
        raise UsageError(f"--scale: expected a value from 0.1 to 1, got {scale}")
    if max_width is not None and max_width < 16:
        raise UsageError(f"--max-width: expected at least 16 pixels, got {max_width}")


def output_size(width: int, height: int, scale: float | None = None, max_width: int | None = None) -> tuple[int, int]:
    """Output size (even, at least 2x2) for a ``width`` x ``height`` video.

    ``scale`` multiplies the video's size; ``max_width`` then caps the
    width, keeping the aspect ratio (never enlarging). With neither, the cap
    is :data:`DEFAULT_MAX_WIDTH`; with ``scale`` alone there is no cap, so
    ``scale=1`` is the full size.

    Example:
        >>> output_size(3840, 2160), output_size(3840, 2160, scale=1), output_size(1280, 720)
        ((1920, 1080), (3840, 2160), (1280, 720))

    Raises:
        UsageError: ``scale`` is outside 0.1 to 1 or ``max_width`` is below 16.
    """
    _check_size_options(scale, max_width)
    if scale is None and max_width is None:
        max_width = DEFAULT_MAX_WIDTH
    f = 1.0 if scale is None else scale
    if max_width is not None:
        f = min(f, max_width / width)
    w = max(2, int(round(width * f / 2)) * 2)
    h = max(2, int(round(height * f / 2)) * 2)
    if max_width is not None and w > max_width:
        w -= 2
    return w, h


def _resolve_video(rec: Recording, video: str | Path | None) -> Path:
    if video is not None:
        return Path(video)
    path = rec.video_path
    if path is None:
        raise InputError(f"{rec.folder / 'manifest.json'}: names no source video; pass --video")
    if not path.is_file():
        raise InputError(
            f"{path}: video named in {rec.folder / 'manifest.json'} not found (moved?); "
            "pass its new place with --video"
        )
    return path


#: Suffixes of ``out``: an annotated video, or one frame as a picture.
OUT_SUFFIXES = (".mp4", ".png")


def _check_out(out: Path) -> None:
    """Refuse an output name that cannot be written: an unknown suffix, a folder, a path below a file.

    Raises:
        UsageError: One of those.
    """
    from dtdata.building.output import check_parents

    if out.suffix.lower() not in OUT_SUFFIXES:
        raise UsageError(
            f"{out}: unknown suffix {out.suffix or '(none)'!r} for --out; expected .mp4 (the annotated "
            "video, H.264) or .png (one frame: the first of the window)"
        )
    if out.is_dir():
        raise UsageError(f"{out}: is a folder; expected the path of an .mp4 or .png file")
    check_parents(out, "render (--out)")


def _check_same_video(rec: Recording, info: VideoInfo) -> None:
    """Refuse a video other than the one the recording was built from (size, frame rate, frame count).

    The manifest's ``video`` block records them; a recording without it is not checked.

    Raises:
        InputError: Naming what differs, with both values.
    """
    built = (rec.manifest or {}).get("video") or {}
    if not isinstance(built, dict) or not built.get("width"):
        return
    diffs = []
    w, h = int(built["width"]), int(built.get("height") or 0)
    if (info.width, info.height) != (w, h):
        diffs.append(f"{info.width}x{info.height} pixels, not {w}x{h}")
    fps = float(built.get("fps") or 0.0)
    if fps and abs(info.fps - fps) > 1e-3 * fps:
        diffs.append(f"{info.fps:g} frames/s, not {fps:g}")
    frames = int(built.get("frames") or 0)
    if frames and info.num_frames and abs(info.num_frames - frames) > 1:
        diffs.append(f"{info.num_frames} frames, not {frames}")
    if diffs:
        raise InputError(
            f"{info.path}: not the video recording {rec.recording_id!r} was built from: it has {'; '.join(diffs)} "
            f"(as {rec.folder / 'manifest.json'} records); expected the flight's own video (--video)"
        )


def render_video(
    recording: str | Path,
    out: str | Path,
    start: float | None = None,
    end: float | None = None,
    scale: float | None = None,
    layers: Sequence[str] = DEFAULT_LAYERS,
    video: str | Path | None = None,
    trail_seconds: float = 1.5,
    crf: int = 23,
    preset: str = "ultrafast",
    progress: Callable[[int, int], None] | None = None,
    max_width: int | None = None,
) -> RenderResult:
    """Draw a recording's tracks on its video and write H.264.

    Args:
        recording: A recording folder of a build.
        out: The MP4 file to write; a ``.png`` name writes only the first
            frame of the window, as a picture. Any other suffix is refused.
        start, end: Time window in seconds of recording time (``tracks.time``);
            default: the whole recording.
        scale: Output size relative to the video (0.1 to 1); ``1`` is full
            size. Default: the video's size, made at most ``max_width`` wide.
        layers: Which of :data:`~dtdata.render.overlay.LAYERS` to draw.
        video: The source video; default: the one named in ``manifest.json``.
        trail_seconds: Length of the trails, seconds.
        crf: x264 constant rate factor (lower: better picture, bigger file).
        preset: x264 preset; ``ultrafast`` is quickest, ``veryfast`` gives
            files about a quarter the size at some cost in speed.
        progress: Optional callback ``(frames done, frames total)``.
        max_width: Largest output width in pixels, applied after ``scale``;
            default: :data:`DEFAULT_MAX_WIDTH` when ``scale`` is not given,
            none when it is (see :func:`output_size`).

    Returns:
        What was written, with its frame count and speed.

    Raises:
        InputError: The tracks table or the video is missing or unreadable,
            or the video is not the one the recording was built from (its
            size, frame rate or frame count differ from ``manifest.json``).
        UsageError: An option is out of range, or ``out`` has another
            suffix than ``.mp4`` or ``.png``.
        OutputError: The output file cannot be written.
    """
    _check_size_options(scale, max_width)
    _check_out(Path(out))
    layers = tuple(layers)
    rec = open_recording(recording)
    if rec.tracks is None and rec.manifest is None:
        subs = sorted(p.name for p in rec.folder.iterdir() if (p / "manifest.json").is_file())
        if subs:
            raise UsageError(
                f"{rec.folder}: is a build folder; expected one of its recordings, "
                f"e.g. {rec.folder / subs[0]} (recordings: {', '.join(subs[:8])})"
            )
    rec.require("tracks")
    src = _resolve_video(rec, video)
    inp, info = _open_video(src)
    try:
        _check_same_video(rec, info)
    except InputError:
        inp.close()
        raise
    # The frames are scaled in a thread of their own while the others draw
    # and encode: OpenCV's own worker threads would only compete with them.
    cv_threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        return _render(rec, inp, info, out, start, end, scale, max_width, layers, trail_seconds, crf, preset, progress)
    finally:
        cv2.setNumThreads(cv_threads)
        inp.close()


def _threads() -> int:
    """Decoder and encoder threads: one per core each (FFmpeg and x264 would start more).

    Decoding, drawing and encoding run side by side, so threads beyond the
    core count only add switching.
    """
    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1)


def _open_video(path: Path) -> tuple[av.container.InputContainer, VideoInfo]:
    """The video, opened once: its size and rate are read here and its frames decoded later.

    Raises:
        InputError: The file is missing or unreadable, or has no usable size or rate.
    """
    inp = _open(path)
    try:
        return inp, _stream_info(path, inp.streams.video[0])
    except InputError:
        inp.close()
        raise


def _render(
    rec: Recording,
    inp: av.container.InputContainer,
    info: VideoInfo,
    out: str | Path,
    start: float | None,
    end: float | None,
    scale: float | None,
    max_width: int | None,
    layers: tuple[str, ...],
    trail_seconds: float,
    crf: int,
    preset: str,
    progress: Callable[[int, int], None] | None,
) -> RenderResult:
    src = info.path
    overlay = Overlay.from_recording(rec, trail_seconds)
    fps = rec.fps or info.fps
    num_frames = rec.num_frames or max(info.num_frames - rec.video_start_frame, 0)
    first = 0 if start is None else int(round(start * fps))
    stop = num_frames if end is None else min(num_frames, int(round(end * fps)))
    if start is not None and not 0 <= first < num_frames:
        raise UsageError(f"--start: {start} s is outside the recording (0 to {num_frames / fps:.2f} s)")
    if stop <= first:
        raise UsageError(f"--end: {end} s must be after --start ({(start or 0.0):.2f} s)")
    offset = rec.video_start_frame
    w, h = output_size(info.width, info.height, scale, max_width)
    f_scale = w / info.width
    out = Path(out)
    if not out.parent.is_dir():
        raise OutputError(f"{out.parent}: folder does not exist")
    still = out.suffix.lower() == ".png"
    if still:
        stop = first + 1
    tmp = out.with_name(f".{out.name}.{uuid.uuid4().hex[:8]}.tmp{out.suffix.lower() if still else '.mp4'}")
    total = stop - first
    done = 0
    t0 = time.perf_counter()
    try:
        args = (inp, tmp, offset + first, offset + stop, first, w, h, f_scale, fps, overlay, layers)
        done = _still(*args) if still else _stream(*args, crf, preset, progress, total)
        if done == 0:
            raise InputError(f"{src}: video holds no decodable frame from frame {offset + first} on")
        os.replace(tmp, out)
    except av.error.FFmpegError as exc:
        raise InputError(f"{src}: decoding or encoding failed: {exc}") from None
    except OSError as exc:
        raise OutputError(f"{out}: cannot write the video: {exc}") from None
    finally:
        if tmp.exists():
            tmp.unlink()
    if done < total:
        log.warning("%s: the video ended after %d of %d frames", src, done, total)
    return RenderResult(out, done, w, h, time.perf_counter() - t0)


def yuv_planes(frame: av.VideoFrame) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Views on the Y, U and V planes of a yuv420p frame (rows may be padded)."""
    w, h = frame.width, frame.height
    out = []
    for plane, (pw, ph) in zip(frame.planes, ((w, h), (w // 2, h // 2), (w // 2, h // 2)), strict=True):
        a = np.frombuffer(plane, np.uint8).reshape(-1, plane.line_size)
        out.append(a[:ph, :pw])
    return out[0], out[1], out[2]


def scaled_frames(
    inp: av.container.InputContainer, video_first: int, video_stop: int, w: int, h: int
) -> Iterator[av.VideoFrame]:
    """Frames ``video_first <= i < video_stop`` of an open video as new yuv420p frames of w x h, ready to draw on.

    The decoder's own frames are never written to (it may still refer to
    them); each is copied, or scaled, into a new frame. The caller closes ``inp``.
    """
    ist = inp.streams.video[0]
    ist.thread_type = "AUTO"
    ist.thread_count = _threads()
    for index, frame in enumerate(inp.decode(ist)):
        if index < video_first:
            continue
        if index >= video_stop:
            break
        if frame.format.name != "yuv420p" or frame.width % 2 or frame.height % 2:
            yield frame.reformat(width=w, height=h, format="yuv420p")
            continue
        out = av.VideoFrame(w, h, "yuv420p")
        for s_plane, d_plane in zip(yuv_planes(frame), yuv_planes(out), strict=True):
            if s_plane.shape == d_plane.shape:
                np.copyto(d_plane, s_plane)
            elif d_plane.flags.c_contiguous:
                # Straight into the new frame (OpenCV writes to a dst of the right size in place).
                cv2.resize(s_plane, d_plane.shape[::-1], dst=d_plane, interpolation=cv2.INTER_AREA)
            else:
                np.copyto(d_plane, cv2.resize(s_plane, d_plane.shape[::-1], interpolation=cv2.INTER_AREA))
        yield out


class _Writer:
    """Encodes frames and writes the packets in a background thread, ``depth`` frames behind.

    :meth:`put` hands a finished frame over (the caller must not touch it
    again); :meth:`close` ends the stream, flushing the encoder unless told
    to drop the rest, and raises an error met in the thread.
    """

    _FLUSH = object()
    _DROP = object()

    def __init__(self, container: av.container.OutputContainer, stream: Any, depth: int = 3) -> None:
        self._out, self._stream = container, stream
        self._q: queue.Queue[Any] = queue.Queue(maxsize=depth)
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        failed = False
        while True:
            item = self._q.get()
            if item is self._DROP or (failed and item is self._FLUSH):
                return
            if failed:
                continue  # keep taking frames so that put() never blocks for good
            try:
                for packet in self._stream.encode(None if item is self._FLUSH else item):
                    self._out.mux(packet)
            except BaseException as exc:  # handed to the caller
                self._error, failed = exc, True
                continue
            if item is self._FLUSH:
                return

    def put(self, frame: av.VideoFrame) -> None:
        if self._error is not None:
            raise self._error
        self._q.put(frame)

    def close(self, flush: bool = True) -> None:
        self._q.put(self._FLUSH if flush else self._DROP)
        self._thread.join()
        if self._error is not None and flush:
            raise self._error


def _still(
    inp: av.container.InputContainer,
    dst: Path,
    video_first: int,
    video_stop: int,
    rec_first: int,
    w: int,
    h: int,
    f_scale: float,
    fps: float,
    overlay: Overlay,
    layers: tuple[str, ...],
) -> int:
    """Draw one frame and write it as PNG."""
    for frame in scaled_frames(inp, video_first, video_first + 1, w, h):
        y, u, v = yuv_planes(frame)
        draw_shapes(YuvCanvas(y, u, v), overlay.frame(rec_first), layers, f_scale)
        i420 = np.concatenate([y.ravel(), u.ravel(), v.ravel()]).reshape(h * 3 // 2, w)
        bgr = cv2.cvtColor(i420, cv2.COLOR_YUV2BGR_I420)
        if not cv2.imwrite(str(dst), bgr, [cv2.IMWRITE_PNG_COMPRESSION, 9]):
            raise OSError(f"cannot write {dst}")
        return 1
    return 0


def _stream(
    inp: av.container.InputContainer,
    dst: Path,
    video_first: int,
    video_stop: int,
    rec_first: int,
    w: int,
    h: int,
    f_scale: float,
    fps: float,
    overlay: Overlay,
    layers: tuple[str, ...],
    crf: int,
    preset: str,
    progress: Callable[[int, int], None] | None,
    total: int,
) -> int:
    outp = av.open(str(dst), mode="w", format="mp4", options={"movflags": "+faststart"})
    try:
        rate = Fraction(fps).limit_denominator(1001)
        ost = outp.add_stream("libx264", rate=rate)
        ost.width, ost.height, ost.pix_fmt = w, h, "yuv420p"
        ost.options = {"crf": str(crf), "preset": preset, "threads": str(_threads())}
        ost.codec_context.thread_type = "AUTO"
        writer = _Writer(outp, ost)
        done = 0
        try:
            for frame in prefetch(scaled_frames(inp, video_first, video_stop, w, h)):
                draw_shapes(YuvCanvas(*yuv_planes(frame)), overlay.frame(rec_first + done), layers, f_scale)
                frame.pts = done
                frame.time_base = Fraction(1) / rate
                writer.put(frame)
                done += 1
                if progress is not None and (done % 10 == 0 or done == total):
                    progress(done, total)
        except BaseException:
            writer.close(flush=False)
            raise
        writer.close()
    finally:
        outp.close()
    return done
