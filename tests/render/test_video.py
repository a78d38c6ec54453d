"""`dtdata render`: boxes land on the vehicles, the file plays, bad input is named."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import av
import cv2
import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner

from dtdata.cli import main
from dtdata.errors import UsageError
from dtdata.render.canvas import YuvCanvas, bgr_to_yuv
from dtdata.render.overlay import CLASS_COLORS, Overlay, lane_centre_lines
from dtdata.render.recording import open_recording
from dtdata.render.video import DEFAULT_MAX_WIDTH, output_size, parse_layers, render_video


def _frames(path: Path) -> list[np.ndarray]:
    with av.open(str(path)) as c:
        return [f.to_ndarray(format="bgr24") for f in c.decode(video=0)]


def test_oriented_boxes_follow_the_vehicles_while_the_camera_drifts(small_build: Path) -> None:
    rec = open_recording(small_build / "a")
    assert rec.registration is not None and not np.allclose(
        rec.registration[["h13", "h23"]].to_numpy(), 0, atol=0.5
    ), "the fixture's camera should drift"
    ov = Overlay.from_recording(rec)
    t = rec.tracks[rec.tracks.bboxLeft.notna() & ~rec.tracks.atBorder]
    err = []
    for frame, rows in t.groupby("frame"):
        s = ov.frame(int(frame))
        for _, r in rows.iterrows():
            k = int(np.flatnonzero(s.track_ids == r.trackId)[0])
            centre = s.boxes[k].mean(axis=0)
            bbox_centre = (r.bboxLeft + r.bboxWidth / 2, r.bboxTop + r.bboxHeight / 2)
            err.append(np.hypot(*(centre - bbox_centre)))
    # The detection box (frame pixels) and the box drawn from ground
    # position, heading and size agree to a few pixels.
    assert len(err) > 100 and np.median(err) < 2.0 and np.percentile(err, 95) < 5.0


def test_render_writes_browser_h264_with_boxes_in_class_colours(small_build: Path, tmp_path: Path) -> None:
    out = tmp_path / "a.mp4"
    res = CliRunner().invoke(main, ["render", str(small_build / "a"), "--out", str(out), "--start", "1", "--end", "2"])
    assert res.exit_code == 0, res.output
    assert "30 frames, 640x360" in res.output
    with av.open(str(out)) as c:
        s = c.streams.video[0]
        assert (s.codec_context.name, s.codec_context.pix_fmt) == ("h264", "yuv420p")
        assert s.codec_context.profile in ("Constrained Baseline", "Baseline", "Main", "High")
    rendered = _frames(out)
    assert len(rendered) == 30
    rec = open_recording(small_build / "a")
    ov = Overlay.from_recording(rec)
    src = _frames(rec.video_path)
    hits = 0
    for k in (0, 15, 29):
        s = ov.frame(30 + k)
        diff = np.abs(rendered[k].astype(int) - src[30 + k].astype(int)).sum(axis=2)
        for box, cls in zip(s.boxes, s.classes, strict=True):
            corner = np.round(box[0]).astype(int)
            x, y = corner
            if not (2 <= x < 638 and 2 <= y < 358):
                continue
            patch = diff[y - 1 : y + 2, x - 1 : x + 2]
            colours = rendered[k][y - 1 : y + 2, x - 1 : x + 2].reshape(-1, 3).astype(int)
            want = np.array(CLASS_COLORS[str(cls)])
            assert patch.max() > 40, f"frame {k}: nothing drawn at box corner {corner}"
            # The line is 1 px, anti-aliased and chroma-subsampled: its
            # nearest pixel carries the class colour.
            assert np.abs(colours - want).max(axis=1).min() < 80, (colours, want)
            hits += 1
    assert hits >= 5
    # Away from every vehicle, trail and GCP the picture is the source picture.
    assert np.median(np.abs(rendered[0].astype(int) - src[30].astype(int))) < 4


def test_render_scale_layers_and_a_moved_video(small_build: Path, tmp_path: Path) -> None:
    rec_dir = tmp_path / "a"
    shutil.copytree(small_build / "a", rec_dir)
    video = open_recording(rec_dir).video_path
    moved = tmp_path / "moved.mp4"
    shutil.copy(video, moved)
    m = json.loads((rec_dir / "manifest.json").read_text())
    m["inputs"]["video"]["path"] = str(tmp_path / "gone" / "video.mp4")
    (rec_dir / "manifest.json").write_text(json.dumps(m))
    res = CliRunner().invoke(main, ["render", str(rec_dir), "--out", str(tmp_path / "x.mp4")])
    assert res.exit_code == 1
    assert "gone/video.mp4" in res.output and "not found" in res.output and "--video" in res.output
    assert not (tmp_path / "x.mp4").exists()
    r = render_video(rec_dir, tmp_path / "x.mp4", end=0.5, scale=0.5, layers=("boxes",), video=moved)
    assert (r.frames, r.width, r.height) == (15, 320, 180)


def test_render_refuses_bad_options(small_build: Path, tmp_path: Path) -> None:
    with pytest.raises(UsageError, match="unknown layer 'box'"):
        parse_layers("box,ids")
    assert parse_layers("all")[0] == "lanes"
    res = CliRunner().invoke(main, ["render", str(small_build / "a"), "--out", str(tmp_path / "x.mp4"), "--start", "99"])
    assert res.exit_code == 2 and "--start: 99" in res.output
    res = CliRunner().invoke(main, ["render", str(small_build), "--out", str(tmp_path / "x.mp4")])
    assert res.exit_code == 2 and "is a build folder; expected one of its recordings" in res.output
    assert "recordings: a, b" in res.output


def test_render_without_tracks_table_names_the_file(small_build: Path, tmp_path: Path) -> None:
    rec_dir = tmp_path / "b"
    shutil.copytree(small_build / "b", rec_dir)
    (rec_dir / "tracks.parquet").unlink()
    res = CliRunner().invoke(main, ["render", str(rec_dir), "--out", str(tmp_path / "x.mp4")])
    assert res.exit_code == 1 and "tracks.parquet: not found" in res.output


def test_render_of_a_recording_without_vehicles_is_the_plain_video(small_build: Path, tmp_path: Path) -> None:
    rec_dir = tmp_path / "b"
    shutil.copytree(small_build / "b", rec_dir)
    t = pq.read_table(rec_dir / "tracks.parquet")
    pq.write_table(t.slice(0, 0), rec_dir / "tracks.parquet")
    r = render_video(rec_dir, tmp_path / "e.mp4", end=0.2, layers=("boxes", "ids", "trails"))
    assert r.frames == 6


def test_canvas_draws_colour_into_all_three_planes() -> None:
    buf = np.full((90, 80), 16, np.uint8)
    buf[60:] = 128
    c = YuvCanvas.from_buffer(buf, 80, 60)
    c.rect(10, 10, 30, 30, (0, 0, 255), filled=True)
    y, u, v = bgr_to_yuv((0, 0, 255))
    assert (c.y[20, 20], c.u[10, 10], c.v[10, 10]) == (y, u, v)
    with pytest.raises(ValueError, match="even"):
        YuvCanvas.from_buffer(np.zeros((4, 3), np.uint8), 3, 3)


def test_lane_lines_follow_the_lanes_of_the_rows(small_build: Path) -> None:
    rec = open_recording(small_build / "b")
    t = rec.tracks.copy()
    # Lanes as a lane stage would number them: tracks grouped by their
    # lateral position (gaps of over 1.5 m between groups).
    y = t.groupby("trackId").yCenter.median().sort_values()
    lane_of = pd.Series(np.r_[1, 1 + np.cumsum(np.diff(y.to_numpy()) > 1.5)], index=y.index)
    t["laneId"] = t.trackId.map(lane_of)
    lines = lane_centre_lines(t)
    assert sorted(lines) == sorted(lane_of.unique()) and len(lines) >= 2
    for lane, line in lines.items():
        rows = t[t.laneId == lane]
        # Each vertex lies within the band of the lane's own rows.
        assert len(line) >= 2
        assert ((line[:, 1] > rows.yCenter.min() - 0.3) & (line[:, 1] < rows.yCenter.max() + 0.3)).all()
    rec.tracks = t
    # With the build's lane geometry in the manifest, those lanes are drawn ...
    recorded = rec.manifest["lanes"]["lanes"]
    assert len(recorded) >= 2
    ov = Overlay.from_recording(rec)
    assert ov.num_lanes == len(recorded) and len(ov.frame(0).lanes) == len(recorded)
    # ... else the lines estimated from the rows' laneId.
    rec.manifest = {k: v for k, v in rec.manifest.items() if k != "lanes"}
    ov = Overlay.from_recording(rec)
    assert ov.num_lanes == len(lines) and len(ov.frame(0).lanes) == len(lines)
    assert lane_centre_lines(rec.tracks.assign(laneId=None)) == {}


def test_a_recording_that_starts_late_in_its_video_is_drawn_on_the_right_frames(small_build: Path, tmp_path: Path) -> None:
    # The same recording as if the recipe had said start: 0.5 s.
    late = tmp_path / "late"
    shutil.copytree(small_build / "b", late)
    k = 15
    t = pq.read_table(late / "tracks.parquet").to_pandas()
    t = t[t.frame >= k].assign(frame=lambda d: (d.frame - k).astype("int32"), time=lambda d: d.time - 0.5)
    pq.write_table(pa.Table.from_pandas(t, schema=pq.read_schema(late / "tracks.parquet"), preserve_index=False), late / "tracks.parquet")
    rm = pq.read_table(late / "recordingMeta.parquet").to_pandas()
    rm["videoStart"] = 0.5
    rm["numFrames"] = rm["numFrames"] - k
    pq.write_table(pa.Table.from_pandas(rm, schema=pq.read_schema(late / "recordingMeta.parquet"), preserve_index=False), late / "recordingMeta.parquet")
    reg = pq.read_table(late / "frames.parquet").to_pandas()
    reg = reg[reg.frame >= k].assign(frame=lambda d: (d.frame - k).astype("int32"))
    pq.write_table(pa.Table.from_pandas(reg, preserve_index=False), late / "frames.parquet")
    layers = ("boxes", "ids", "speed", "gcps")
    render_video(small_build / "b", tmp_path / "orig.png", start=k / 30, layers=layers)
    render_video(late, tmp_path / "late.png", start=0, layers=layers)
    a, b = cv2.imread(str(tmp_path / "orig.png")), cv2.imread(str(tmp_path / "late.png"))
    assert a.shape == (360, 640, 3) and np.array_equal(a, b)
    # ... and not the frame at the start of the video.
    render_video(small_build / "b", tmp_path / "first.png", start=0, layers=layers)
    assert not np.array_equal(cv2.imread(str(tmp_path / "first.png")), b)


def test_output_size_is_at_most_1920_wide_by_default_and_scale_1_is_full_size() -> None:
    assert output_size(3840, 2160) == (DEFAULT_MAX_WIDTH, 1080) == (1920, 1080)
    assert output_size(3840, 2160, scale=1) == (3840, 2160)
    assert output_size(3840, 2160, scale=0.25) == (960, 540)
    assert output_size(1280, 720) == (1280, 720)  # never enlarged
    assert output_size(3840, 2160, max_width=1280) == (1280, 720)
    # Both: scale first, then the cap; sizes stay even and within the cap.
    assert output_size(3840, 2160, scale=0.5, max_width=1000) == (1000, 562)
    assert output_size(2160, 3840) == (1920, 3414)
    w, h = output_size(3840, 2160, max_width=1001)
    assert w <= 1001 and w % 2 == 0 and h % 2 == 0
    with pytest.raises(UsageError, match="--max-width: expected at least 16"):
        output_size(3840, 2160, max_width=8)
    with pytest.raises(UsageError, match="--scale"):
        output_size(3840, 2160, scale=2)


def test_max_width_renders_a_smaller_video_with_the_drawing_in_place(small_build: Path, tmp_path: Path) -> None:
    rec = open_recording(small_build / "a")
    res = CliRunner().invoke(
        main, ["render", str(rec.folder), "--out", str(tmp_path / "s.mp4"), "--end", "0.5", "--max-width", "320"]
    )
    assert res.exit_code == 0, res.output
    assert "15 frames, 320x180" in res.output
    with av.open(str(tmp_path / "s.mp4")) as c:
        assert (c.streams.video[0].width, c.streams.video[0].height) == (320, 180)
    res = CliRunner().invoke(main, ["render", str(rec.folder), "--out", str(tmp_path / "x.mp4"), "--max-width", "8"])
    assert res.exit_code == 2 and "--max-width: expected at least 16 pixels, got 8" in res.output
    r = render_video(rec.folder, tmp_path / "t.mp4", end=0.2, scale=0.5, max_width=200)
    assert (r.width, r.height) == (200, 112)
    # The small picture is drawn where the full-size one is, shrunk.
    def drawn(**kw: object) -> np.ndarray:
        """Pixels that the drawing changed (against the same frame drawn with no layer)."""
        pics = []
        for name, layers in (("plain", ()), ("drawn", ("boxes", "trails"))):
            render_video(rec.folder, tmp_path / f"{name}.png", start=1, layers=layers, **kw)  # type: ignore[arg-type]
            pics.append(cv2.imread(str(tmp_path / f"{name}.png")).astype(int))
        return np.abs(pics[1] - pics[0]).sum(axis=2) > 40

    full, small = drawn(), drawn(max_width=320)
    assert full.shape == (360, 640) and small.shape == (180, 320)
    full_small = full.reshape(180, 2, 320, 2).any(axis=(1, 3)).astype(np.uint8)
    near_full = cv2.dilate(full_small, np.ones((3, 3), np.uint8)) > 0
    assert small.sum() > 100
    # (chroma is drawn at half resolution, so colour spreads a little wider)
    assert (small & near_full).sum() / small.sum() > 0.9
    # An unscaled drawing (the full-size shapes cut to the small picture) would not match.
    unscaled = cv2.dilate(full[:180, :320].astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    assert (small & unscaled).sum() / small.sum() < 0.5


def test_a_failure_while_drawing_stops_all_threads_and_leaves_no_file(
    small_build: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import threading

    import dtdata.render.video as rv

    calls = []
    draw = rv.draw_shapes

    def failing_draw(*args: object) -> None:
        calls.append(1)
        if len(calls) == 5:
            raise RuntimeError("drawing failed")
        draw(*args)

    before = threading.active_count()
    monkeypatch.setattr(rv, "draw_shapes", failing_draw)
    with pytest.raises(RuntimeError, match="drawing failed"):
        render_video(small_build / "a", tmp_path / "x.mp4")
    assert threading.active_count() == before
    assert list(tmp_path.iterdir()) == []


def test_an_encoder_error_in_the_writer_thread_reaches_the_caller() -> None:
    import dtdata.render.video as rv

    class Stream:
        def __init__(self) -> None:
            self.n = 0

        def encode(self, frame: object) -> list[object]:
            self.n += 1
            if self.n == 3:
                raise av.error.InvalidDataError(1094995529, "bad frame")
            return [frame]

    class Container:
        def __init__(self) -> None:
            self.packets: list[object] = []

        def mux(self, packet: object) -> None:
            self.packets.append(packet)

    out = Container()
    w = rv._Writer(out, Stream(), depth=1)  # type: ignore[arg-type]
    with pytest.raises(av.error.FFmpegError, match="bad frame"):
        for k in range(50):
            w.put(k)  # type: ignore[arg-type]
        w.close()
    w.close(flush=False)
    assert out.packets == [0, 1]
    # A stream that ends normally is flushed: the last call is encode(None).
    out = Container()
    w = rv._Writer(out, Stream())  # type: ignore[arg-type]
    w.put("a")  # type: ignore[arg-type]
    w.close()
    assert out.packets == ["a", None]
