"""Videos as users hand them over (cut short, empty, no video at all), and what an interrupted writer leaves."""

from __future__ import annotations

from pathlib import Path

import pytest

from dtdata.building.output import BuildFolder, clean_stale, writer_lock
from dtdata.errors import InputError, UsageError
from dtdata.synth import SynthSpec, render_flight
from dtdata.synth.spec import SpecError
from dtdata.video.decode import iter_frames, probe
from tests.bad_inputs.cases_files import cut, faststart


@pytest.fixture(scope="module")
def whole(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 3 s, 10 fps, 320x180 synthetic flight with its index at the front (as cameras write it)."""
    root = tmp_path_factory.mktemp("video")
    res = render_flight(SynthSpec(seconds=3.0, fps=10.0, resolution=(320, 180), seed=2), root / "flight")
    return faststart(res.video, root / "whole.mp4")


def test_a_whole_video_reaches_its_declared_end(whole: Path) -> None:
    info = probe(whole)
    assert info.num_frames == 30 and info.readable_frames is None
    assert sum(1 for _ in iter_frames(whole)) == 30


def test_a_truncated_video_says_where_decoding_stops(whole: Path, tmp_path: Path) -> None:
    video = cut(whole, tmp_path / "video.mp4", 0.5)
    info = probe(video)
    assert info.num_frames == 30
    assert info.readable_frames is not None and 0 < info.readable_frames < 29
    # Decoding the whole file fails with the count, never a short recording with exit 0 ...
    with pytest.raises(InputError, match=r"video\.mp4: decoding stopped at frame \d+ of 30 \(truncated or corrupt\)"):
        list(iter_frames(video))
    # ... and the readable part, as probe counted it, decodes.
    assert sum(1 for _ in iter_frames(video, 0, info.readable_frames)) == info.readable_frames


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (b"", r"an empty file \(0 bytes\)"),
        (b"id,x,y\n1,2,3\n", r"not a video \(it holds text\)"),
        (bytes(range(256)) * 4, r"not a video \(its first bytes are no video container format\)"),
    ],
    ids=["empty", "text", "binary"],
)
def test_what_a_file_that_is_no_video_is(tmp_path: Path, content: bytes, message: str) -> None:
    video = tmp_path / "video.mp4"
    video.write_bytes(content)
    with pytest.raises(InputError, match=message) as err:
        probe(video)
    assert "Errno" not in str(err.value)


def test_a_video_cut_before_its_index(whole: Path, tmp_path: Path) -> None:
    # The synthetic render keeps its index at the end, as many encoders do.
    video = cut(whole.parent / "flight" / "video.mp4", tmp_path / "video.mp4", 0.6)
    with pytest.raises(InputError, match=r"no readable video stream: .*before its index \(moov box\)") as err:
        probe(video)
    assert "Errno" not in str(err.value)


def test_stale_staging_is_removed_and_a_live_writers_is_kept(tmp_path: Path) -> None:
    out = BuildFolder(tmp_path / "b", "d")
    with out.stage("r1") as st:
        (st / "manifest.json").write_text("{}")
    b = tmp_path / "b"
    (b / ".staging-r1-0badf00d").mkdir()  # its writer was killed: no lock
    (b / ".staging-r4-deadbeef").mkdir()  # killed too: its lock file stays, but nobody holds it
    (b / ".stage-deadbeef.lock").write_text("4242\n")
    (b / ".old-r2-0badf00d").mkdir()  # killed between the renames: r2 is missing
    (b / ".old-r2-0badf00d" / "manifest.json").write_text("{}")
    with writer_lock(b, "1ive1ive"):
        (b / ".staging-r3-1ive1ive").mkdir()  # a live writer's
        removed = clean_stale(b)
        assert (b / ".staging-r3-1ive1ive").is_dir()
    assert ".staging-r1-0badf00d" in removed and ".staging-r4-deadbeef" in removed
    assert not (b / ".staging-r1-0badf00d").exists()
    assert (b / "r2" / "manifest.json").is_file()
    assert sorted(p.name for p in b.iterdir() if p.name.endswith(".lock")) == []


def test_a_rebuilt_recording_keeps_the_users_files(tmp_path: Path) -> None:
    out = BuildFolder(tmp_path / "b", "d")
    for version in ("v1", "v2"):
        with out.stage("r1") as st:
            (st / "manifest.json").write_text("{}")
            (st / "tracks.parquet").write_text(version)
        if version == "v1":
            (tmp_path / "b" / "r1" / "notes.txt").write_text("mine")
    rec = tmp_path / "b" / "r1"
    assert (rec / "tracks.parquet").read_text() == "v2"
    assert (rec / "notes.txt").read_text() == "mine"


def test_a_build_folder_of_another_dataset_is_refused(tmp_path: Path) -> None:
    BuildFolder(tmp_path / "b", "first").ensure()
    with pytest.raises(UsageError, match=r"holds a build of dataset 'first', not 'second'"):
        BuildFolder(tmp_path / "b", "second")


def test_synth_spec_errors_name_their_field() -> None:
    with pytest.raises(SpecError) as err:
        SynthSpec(resolution=(99, 99))
    assert err.value.field == "resolution" and str(err.value).startswith("SynthSpec.resolution must be")


def test_an_interrupted_synth_leaves_no_folder(tmp_path: Path) -> None:
    def stop(done: int, total: int) -> None:
        if done == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        render_flight(SynthSpec(seconds=0.5, resolution=(320, 180)), tmp_path / "new" / "flight", progress=stop)
    assert list((tmp_path / "new").iterdir()) == []


def test_an_export_lists_its_files_and_cleans_only_its_own_leftovers(tmp_path: Path) -> None:
    import json

    from dtdata.formats._common import EXPORT_MARKER, staged_folder

    (tmp_path / ".ex.staging-0badf00d").mkdir()  # an export killed before
    (tmp_path / ".old-mine-0badf00d").mkdir()  # a user's folder that only looks like a leftover
    with staged_folder(tmp_path / "ex", "csv", "build") as st:
        (st / "tracks.csv").write_text("x\n")
    marker = json.loads((tmp_path / "ex" / EXPORT_MARKER).read_text())
    assert marker["files"] == ["tracks.csv"]
    assert not (tmp_path / ".ex.staging-0badf00d").exists()
    assert (tmp_path / ".old-mine-0badf00d").is_dir()
