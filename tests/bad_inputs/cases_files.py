"""Files a user hands over or already has: bad videos, and folders that hold the user's own files.

Videos that are no video, empty, cut short or another flight's get a message
that says which; synth, export, build and render never delete or overwrite
a file that dtdata did not write, and a path below a file is a usage error.
"""

from __future__ import annotations

from pathlib import Path

import av

from dtdata.formats._common import export_build
from dtdata.synth import SynthSpec, render_flight
from tests.bad_inputs import Assets, Case, write_yaml

#: Everything a (re)build may write into the build folder "build", but for a user's file in it.
_BUILD_OUTPUTS = (
    "build",
    "build/.dtdata-build.json",
    "build/.cache*",
    "build/_dataset*",
    "build/f1",
    "build/f1/*.parquet",
    "build/f1/*.json",
    "build/f1/*.png",
)


def faststart(src: Path, dst: Path) -> Path:
    """``src`` remuxed (no re-encoding) with its index (moov box) at the front of the file."""
    with av.open(str(src)) as inp, av.open(str(dst), "w", format="mp4", options={"movflags": "+faststart"}) as out:
        ist = inp.streams.video[0]
        ost = out.add_stream_from_template(ist)
        for packet in inp.demux(ist):
            if packet.dts is None:
                continue
            packet.stream = ost
            out.mux(packet)
    return dst


def cut(src: Path, dst: Path, fraction: float) -> Path:
    """The first ``fraction`` of ``src``'s bytes, as a file cut short while copying would be."""
    data = src.read_bytes()
    dst.write_bytes(data[: int(len(data) * fraction)])
    return dst


def resized(src: Path, dst: Path, size: tuple[int, int]) -> Path:
    """``src`` re-encoded at another frame size (same frames and rate): another flight's video, to the renderer."""
    with av.open(str(src)) as inp, av.open(str(dst), "w", format="mp4") as out:
        ist = inp.streams.video[0]
        ost = out.add_stream("libx264", rate=ist.average_rate)
        ost.width, ost.height, ost.pix_fmt = size[0], size[1], "yuv420p"
        for frame in inp.decode(ist):
            for packet in ost.encode(frame.reformat(width=size[0], height=size[1], format="yuv420p")):
                out.mux(packet)
        for packet in ost.encode(None):
            out.mux(packet)
    return dst


def _build_of(folder: Path, assets: Assets, video: Path, **flight: object) -> list[str]:
    recipe = assets.recipe(video=video.name, **flight)
    write_yaml(folder / "recipe.yaml", recipe)
    return ["build", "recipe.yaml"]


def _text_video(folder: Path, assets: Assets) -> list[str]:
    video = folder / "video.mp4"
    video.write_text("ffmpeg -i in.mov video.mp4\n")
    return _build_of(folder, assets, video)


def _empty_video(folder: Path, assets: Assets) -> list[str]:
    video = folder / "video.mp4"
    video.write_bytes(b"")
    return _build_of(folder, assets, video)


def _cut_video(folder: Path, assets: Assets) -> list[str]:
    # The synthetic video keeps its index at the end: cut, it has none.
    return _build_of(folder, assets, cut(assets.video, folder / "video.mp4", 0.49))


def _truncated_video(folder: Path, assets: Assets, **flight: object) -> list[str]:
    whole = faststart(assets.video, folder / "whole.mp4")
    video = cut(whole, folder / "video.mp4", 0.49)
    whole.unlink()
    return _build_of(folder, assets, video, **flight)


def _assets_recipe(folder: Path, assets: Assets, **dataset: object) -> list[str]:
    """A recipe of the assets' own flight (dataset "assets"), building into the copied build."""
    assets.copy_build(folder)
    recipe = assets.recipe(video=str(assets.video), truth=str(assets.truth))
    recipe["dataset"] = {"name": "assets", "output": "build", **dataset}
    write_yaml(folder / "recipe.yaml", recipe)
    return ["build", "recipe.yaml"]


def _force_keeps_user_file(folder: Path, assets: Assets) -> list[str]:
    argv = _assets_recipe(folder, assets)
    (folder / "build" / "f1" / "notes.txt").write_text("wind from the west, 4 m/s\n")
    return [*argv, "--force"]


def _stale_staging(folder: Path, assets: Assets) -> list[str]:
    argv = _assets_recipe(folder, assets)
    (folder / "build" / ".staging-f1-0badf00d").mkdir()
    (folder / "build" / ".staging-f1-0badf00d" / "tracks.parquet").write_bytes(b"half")
    return argv


def _other_dataset(folder: Path, assets: Assets) -> list[str]:
    assets.copy_build(folder)
    assets.copy_video(folder)
    write_yaml(folder / "recipe.yaml", assets.recipe())  # dataset "bad" into build/ of dataset "assets"
    return ["build", "recipe.yaml"]


def _build_below_file(folder: Path, assets: Assets) -> list[str]:
    assets.copy_video(folder)
    (folder / "notes.txt").write_text("mine\n")
    recipe = assets.recipe()
    recipe["dataset"]["output"] = "notes.txt/build"
    write_yaml(folder / "recipe.yaml", recipe)
    return ["build", "recipe.yaml"]


def _synth_over_user_video(folder: Path, assets: Assets) -> list[str]:
    (folder / "flight").mkdir()
    assets.copy_video(folder / "flight", "video.mp4")
    return ["synth", "--seconds", "0.5", "--fps", "4", "--resolution", "320x180", "--out", "flight"]


def _synth_again(folder: Path, assets: Assets) -> list[str]:
    render_flight(SynthSpec(seconds=0.5, fps=4.0, resolution=(320, 180)), folder / "flight")
    return ["synth", "--seconds", "0.5", "--fps", "4", "--resolution", "320x180", "--seed", "1", "--out", "flight"]


def _synth_below_file(folder: Path, assets: Assets) -> list[str]:
    (folder / "notes.txt").write_text("mine\n")
    return ["synth", "--seconds", "0.5", "--out", "notes.txt/flight"]


def _earlier_export(folder: Path, assets: Assets, notes: bool) -> list[str]:
    build = assets.copy_build(folder)
    export_build(build, "csv", folder / "ex")
    if notes:
        (folder / "ex" / "notes.txt").write_text("exported for the March report\n")
    return ["export", "build", "--to", "csv", "--dest", "ex"]


def _export_below_file(folder: Path, assets: Assets) -> list[str]:
    assets.copy_build(folder)
    (folder / "notes.txt").write_text("mine\n")
    return ["export", "build", "--to", "csv", "--dest", "notes.txt/ex"]


def _render(folder: Path, assets: Assets, *args: str) -> list[str]:
    assets.copy_build(folder)
    return ["render", "build/f1", *args]


def _render_other_video(folder: Path, assets: Assets) -> list[str]:
    resized(assets.video, folder / "other.mp4", (160, 90))
    return _render(folder, assets, "--out", "f1.mp4", "--video", "other.mp4")


def _render_below_file(folder: Path, assets: Assets) -> list[str]:
    (folder / "notes.txt").write_text("mine\n")
    return _render(folder, assets, "--out", "notes.txt/f1.mp4")


CASES = [
    # Videos that are none, or only part of one.
    Case("files-video-text", _text_video, 1, r"video\.mp4: not a video \(it holds text\)"),
    Case("files-video-empty", _empty_video, 1, r"video\.mp4: an empty file \(0 bytes\)"),
    Case("files-video-cut-no-index", _cut_video, 1, r"video\.mp4: no readable video stream.*cut short"),
    Case(
        "files-video-truncated",
        _truncated_video,
        1,
        r"video\.mp4: decoding stopped at frame \d+ of 20 \(truncated or corrupt\).*set end: [\d.]+ \(seconds\)",
    ),
    Case(
        "files-video-truncated-end-builds-readable-part",
        lambda f, a: _truncated_video(f, a, end=0.2),
        0,
        r"f1",
        changes=_BUILD_OUTPUTS,
    ),
    # Never delete or overwrite a user's file.
    Case("files-synth-over-user-video", _synth_over_user_video, 2, r"flight: holds video\.mp4, not written by dtdata synth"),
    Case("files-synth-again-into-its-folder", _synth_again, 0, r"^synth: render", changes=("flight/*",)),
    Case("files-export-keeps-user-notes", lambda f, a: _earlier_export(f, a, True), 2, r"ex: .*notes\.txt"),
    Case("files-export-over-earlier-export", lambda f, a: _earlier_export(f, a, False), 0, r"ex", changes=("ex", "ex/*")),
    Case("files-build-force-keeps-user-file", _force_keeps_user_file, 0, r"f1", changes=_BUILD_OUTPUTS),
    Case("files-build-other-dataset", _other_dataset, 2, r"build: holds a build of dataset 'assets', not 'bad'"),
    Case(
        "files-build-removes-stale-staging",
        _stale_staging,
        0,
        r"f1",
        changes=(*_BUILD_OUTPUTS, "build/.staging-f1-0badf00d*"),
    ),
    # A path below a file is a usage error (2), as a path that is a file is.
    Case("files-build-below-file", _build_below_file, 2, r"notes\.txt/build: notes\.txt is a file"),
    Case("files-synth-below-file", _synth_below_file, 2, r"notes\.txt/flight: notes\.txt is a file"),
    Case("files-export-below-file", _export_below_file, 2, r"notes\.txt/ex: notes\.txt is a file"),
    Case("files-render-below-file", _render_below_file, 2, r"notes\.txt/f1\.mp4: notes\.txt is a file"),
    # render: what --out may be called, and only the flight's own video.
    Case("files-render-unknown-suffix", lambda f, a: _render(f, a, "--out", "f1.avi"), 2, r"f1\.avi: unknown suffix '\.avi'"),
    Case(
        "files-render-other-video",
        _render_other_video,
        1,
        r"other\.mp4: not the video recording 'f1' was built from: it has 160x90 pixels, not 320x180",
    ),
    # synth messages name the options, not SynthSpec's fields.
    Case(
        "files-synth-resolution-odd",
        lambda f, a: ["synth", "--resolution", "99x99", "--out", "flight"],
        2,
        r"^Error: --resolution: expected WIDTHxHEIGHT.*got 99x99$",
    ),
    Case(
        "files-synth-no-frame",
        lambda f, a: ["synth", "--seconds", "0.01", "--fps", "1", "--out", "flight"],
        2,
        r"^Error: --seconds: must give at least one frame",
    ),
    Case(
        "files-synth-red-light-backwards",
        lambda f, a: ["synth", "--red-light", "5", "2", "--out", "flight"],
        2,
        r"^Error: --red-light: expected START END seconds",
    ),
]

__all__ = ["CASES", "faststart", "cut", "resized"]
