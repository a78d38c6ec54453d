"""`dtdata export`: each format's layout, units and sentinels, and a lossless re-import."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner

from dtdata.cli import main
from dtdata.errors import InputError
from dtdata.formats import highd, ind, mot, ngsim
from dtdata.formats._common import FEET, export_build, read_build
from dtdata.formats.plain_csv import CsvExporter
from dtdata.registry import resolve
from tests.conftest import SHARED_DATA
from tests.tables_factory import FPS, make_build

HIGHD_FIXTURE = SHARED_DATA / "highd_fixture" / "highD-dataset-v1.0" / "data"


@pytest.fixture(scope="module")
def build(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_build(tmp_path_factory.mktemp("tiny") / "build")


@pytest.fixture(scope="module")
def original(build: Path):
    return read_build(build)[0]


def _export(build: Path, fmt: str, dest: Path) -> Path:
    res = CliRunner().invoke(main, ["export", str(build), "--to", fmt, "--dest", str(dest)])
    assert res.exit_code == 0, res.output
    assert "wrote" in res.output
    return dest


def _same(a: pd.DataFrame, b: pd.DataFrame, cols: dict[str, float], key=("trackId", "frame")) -> None:
    """Equal on every column within its tolerance, missing where the other is missing."""
    a = a.sort_values(list(key)).reset_index(drop=True)
    b = b.sort_values(list(key)).reset_index(drop=True)
    assert len(a) == len(b)
    for name, tol in cols.items():
        x = pd.to_numeric(a[name], errors="coerce").to_numpy(float)
        y = pd.to_numeric(b[name], errors="coerce").to_numpy(float)
        assert np.array_equal(np.isnan(x), np.isnan(y)), f"{name}: missing values differ"
        ok = ~np.isnan(x)
        assert np.allclose(x[ok], y[ok], rtol=0, atol=tol), f"{name}: off by {np.abs(x[ok] - y[ok]).max()}"


def test_every_format_is_a_registered_exporter() -> None:
    for name in ("highd", "ind", "ngsim", "mot", "csv"):
        assert resolve("exporter", name).name == name


# ------------------------------------------------------------------ highD


def test_highd_layout_sentinels_and_corner(build: Path, original, tmp_path: Path) -> None:
    out = _export(build, "highd", tmp_path / "hd")
    assert sorted(p.name for p in out.iterdir()) == [
        "01_recordingMeta.csv", "01_tracks.csv", "01_tracksMeta.csv", "export.json"
    ]  # fmt: skip
    tr = pd.read_csv(out / "01_tracks.csv")
    tm = pd.read_csv(out / "01_tracksMeta.csv")
    rm = pd.read_csv(out / "01_recordingMeta.csv", dtype={"month": str})
    assert tuple(tr.columns) == highd.TRACKS_COLUMNS
    assert tuple(tm.columns) == highd.TRACKS_META_COLUMNS
    assert tuple(rm.columns) == highd.RECORDING_META_COLUMNS
    # 1-based frames; vehicle 4 enters at dtdata frame 10.
    assert tr.frame.min() == 1 and tm.set_index("id").loc[4, "initialFrame"] == 11
    # Box corner, y down: vehicle 1 (4.5 x 1.9 m) at x = 40, y = +1.75 at frame 0.
    row = tr[(tr.id == 1) & (tr.frame == 1)].iloc[0]
    assert row.x == pytest.approx(40 - 2.25) and row.y == pytest.approx(-1.75 - 0.95)
    assert (row.width, row.height) == (4.5, 1.9)
    # 0 in tracks where there is no such vehicle; -1 for minima in tracksMeta.
    assert row.precedingId == 0 and row.followingId == 2 and row.dhw == 0 and row.ttc == 0
    assert tm.set_index("id").loc[1, ["minDHW", "minTHW", "minTTC"]].tolist() == [-1, -1, -1]
    # Vehicle 2 never closes in on 1 (no ttc); their gap 30 + t - t²/4 - (4.5 + 4.2) / 2 m
    # grows over the 1.96 s of the track, so its smallest is the first: 25.65 m.
    assert tm.set_index("id").loc[2, "minTTC"] == -1
    assert tm.set_index("id").loc[2, "minDHW"] == pytest.approx(25.65, abs=6e-4)
    follower = tr[(tr.id == 2) & (tr.frame == 1)].iloc[0]
    assert follower.precedingId == 1 and follower.precedingXVelocity == pytest.approx(25.0)
    assert set(tm["class"]) == {"Car", "Van", "Truck"}
    assert rm.loc[0, "speedLimit"] == pytest.approx(100 / 3.6, abs=1e-3)
    assert (rm.loc[0, "month"], rm.loc[0, "weekDay"]) == ("12.2026", "Mon")


def test_highd_header_is_the_real_one() -> None:
    if not HIGHD_FIXTURE.is_dir():
        pytest.skip(f"highD fixture not found at {HIGHD_FIXTURE}")
    for table, cols in (("tracks", highd.TRACKS_COLUMNS), ("tracksMeta", highd.TRACKS_META_COLUMNS)):
        header = (HIGHD_FIXTURE / f"01_{table}.csv").read_text().splitlines()[0].split(",")
        assert tuple(header) == cols
    rec_header = (HIGHD_FIXTURE / "01_recordingMeta.csv").read_text().splitlines()[0].split(",")
    assert all(c in highd.RECORDING_META_COLUMNS for c in rec_header)


def test_highd_reader_reads_real_highd() -> None:
    if not HIGHD_FIXTURE.is_dir():
        pytest.skip(f"highD fixture not found at {HIGHD_FIXTURE}")
    rec = highd.HighdExporter().read(HIGHD_FIXTURE)[0]
    t = rec.tracks.set_index(["trackId", "frame"])
    # 01_tracks.csv line 2: frame 1, id 1, x 362.26, y 21.68, 4.85 x 2.12 m, no preceding, following 3.
    row = t.loc[(1, 0)]
    assert row.xCenter == pytest.approx(362.26 + 4.85 / 2) and row.yCenter == pytest.approx(-(21.68 + 2.12 / 2))
    assert np.isnan(row.precedingId) and row.followingId == 3 and np.isnan(row.dhw) and row.laneId == 5
    assert t.loc[(2, 1), "dhw"] == pytest.approx(112.62) and t.loc[(2, 1), "precedingId"] == 13
    m = rec.tracksMeta.set_index("trackId")
    assert np.isnan(m.loc[1, "minDHW"]) and m.loc[2, "minDHW"] == pytest.approx(112.62)
    assert list(m["class"]) == ["car", "car"] and m.loc[2, "finalFrame"] == 129
    assert rec.frame_rate == 25 and rec.recordingMeta.loc[0, "locationId"] == "2"


def test_highd_round_trip(build: Path, original, tmp_path: Path) -> None:
    out = _export(build, "highd", tmp_path / "hd")
    back = highd.HighdExporter().read(out)[0]
    assert back.recording_id == "rec1"
    tol = 6e-4  # three decimals written
    cols = dict.fromkeys(["xCenter", "yCenter"], 1.05e-3)  # rounded corner + half a rounded size
    cols |= dict.fromkeys(
        ["xVelocity", "yVelocity", "xAcceleration", "yAcceleration", "speed", "dhw",
         "thw", "ttc"], tol)  # fmt: skip
    cols |= dict.fromkeys(["frame", "time", "laneId", *highd.NEIGHBOURS], 1e-9)
    cols["heading"] = 0.01
    _same(original.tracks, back.tracks, cols)
    meta_cols = dict.fromkeys(["length", "width", "traveledDistance", "minDHW", "minTHW", "minTTC"], tol)
    meta_cols |= dict.fromkeys(["initialFrame", "finalFrame", "numFrames", "drivingDirection", "numLaneChanges"], 0)
    meta_cols |= dict.fromkeys(["minSpeed", "maxSpeed", "meanSpeed"], 2e-3)
    _same(original.tracksMeta, back.tracksMeta, meta_cols, key=("trackId",))
    assert list(back.tracksMeta["class"]) == list(original.tracksMeta["class"])
    r0, r1 = original.recordingMeta.iloc[0], back.recordingMeta.iloc[0]
    for name in ("frameRate", "duration", "numFrames", "numTracks", "locationId", "date", "startTime"):
        assert r0[name] == pytest.approx(r1[name]) if not isinstance(r0[name], str) else r0[name] == r1[name]


# ------------------------------------------------------------------ inD


def test_ind_round_trip(build: Path, original, tmp_path: Path) -> None:
    out = _export(build, "ind", tmp_path / "ind")
    tr = pd.read_csv(out / "01_tracks.csv")
    assert tuple(tr.columns) == ind.TRACKS_COLUMNS
    assert tr.trackId.min() == 0 and tr.frame.min() == 0
    assert (tr.heading >= 0).all() and (tr.heading < 360).all()
    v3 = tr[tr.trackId == 2].iloc[0]  # dtdata vehicle 3, driving -x
    assert v3.heading == pytest.approx(180) and v3.lonVelocity == pytest.approx(20) and v3.latVelocity == pytest.approx(0, abs=1e-4)
    assert pd.read_csv(out / "01_tracksMeta.csv")["class"].tolist() == ["car", "car", "van", "truck_bus"]
    back = ind.IndExporter().read(out)[0]
    cols = dict.fromkeys(["xCenter", "yCenter", "xVelocity", "yVelocity", "xAcceleration", "yAcceleration", "speed"], 1e-5)
    cols |= {"frame": 0, "time": 1e-9, "heading": 1e-4}
    _same(original.tracks, back.tracks, cols)
    _same(original.tracksMeta, back.tracksMeta, {"length": 1e-5, "width": 1e-5, "numFrames": 0}, key=("trackId",))


# ------------------------------------------------------------------ NGSIM


def test_ngsim_units_reference_point_and_clock(build: Path, original, tmp_path: Path) -> None:
    out = _export(build, "ngsim", tmp_path / "ngsim")
    df = pd.read_csv(out / "01_trajectories.csv")
    assert tuple(df.columns) == ngsim.COLUMNS
    v1 = df[df.Vehicle_ID == 1]
    # 10 Hz: 2 s of track give 20 rows, Frame_ID from 1, Global_Time in ms steps of 100.
    assert len(v1) == 20 and v1.Frame_ID.tolist() == list(range(1, 21))
    assert set(np.diff(v1.Global_Time)) == {100}
    assert v1.Global_Time.iloc[0] == pd.Timestamp("2026-12-14T09:30", tz="UTC").value // 10**6
    # Front centre in feet: vehicle 1 is 4.5 m long at x = 40 m, driving +x at 25 m/s.
    assert v1.Global_X.iloc[0] == pytest.approx((40 + 2.25) / FEET, abs=1e-3)
    assert v1.Local_Y.iloc[0] == pytest.approx((40 + 2.25) / FEET, abs=1e-3)
    assert v1.v_Vel.iloc[0] == pytest.approx(25 / FEET, abs=1e-3)
    assert v1.v_length.iloc[0] == pytest.approx(4.5 / FEET, abs=1e-3)
    # Space headway is front to front: gap + the preceding vehicle's length.
    v2 = df[(df.Vehicle_ID == 2) & (df.Frame_ID == 1)].iloc[0]
    assert v2.Preceding == 1 and v2.Space_Headway == pytest.approx((25.65 + 4.5) / FEET, abs=1e-3)
    assert v1.Preceding.iloc[0] == 0 and v1.Space_Headway.iloc[0] == 0 and v1.Time_Headway.iloc[0] == 0
    assert df.set_index("Vehicle_ID").v_Class.to_dict() == {1: 2, 2: 2, 3: 2, 4: 3}


def test_ngsim_round_trip_at_10_hz(build: Path, original, tmp_path: Path) -> None:
    out = _export(build, "ngsim", tmp_path / "ngsim")
    back = ngsim.NgsimExporter().read(out)[0]
    want = ngsim.resample(original.tracks)
    want["frame"] = np.round(want.time * 10).astype(int)
    assert back.frame_rate == 10
    cols = dict.fromkeys(["xCenter", "yCenter", "speed"], 2e-3)
    cols |= dict.fromkeys(["xVelocity", "yVelocity"], 5e-3)  # heading re-estimated from the path
    cols |= dict.fromkeys(["frame", "laneId", "precedingId", "followingId"], 0)
    cols |= {"heading": 0.05, "dhw": 2e-3}
    _same(want, back.tracks, cols)
    # At times that are original frames (every 0.2 s at 25 Hz), the values are the original rows.
    orig = original.tracks.assign(key=np.round(original.tracks.time * 10, 6)).set_index(["trackId", "key"])
    got = back.tracks.assign(key=np.round(back.tracks.time * 10, 6)).set_index(["trackId", "key"])
    common = orig.index.intersection(got.index)
    assert len(common) == len(back.tracks) // 2
    assert np.allclose(orig.loc[common, "xCenter"], got.loc[common, "xCenter"], atol=2e-3)


def test_ngsim_reader_accepts_mixed_case(tmp_path: Path, build: Path) -> None:
    out = _export(build, "ngsim", tmp_path / "ngsim")
    text = (out / "01_trajectories.csv").read_text().replace("Vehicle_ID", "vehicle_id").replace("v_length", "v_Length")
    odd = tmp_path / "odd"
    odd.mkdir()
    (odd / "i80_trajectories.csv").write_text(text)
    back = ngsim.NgsimExporter().read(odd)[0]
    assert sorted(back.tracksMeta.trackId) == [1, 2, 3, 4]


# ------------------------------------------------------------------ MOT, CSV


def test_mot_round_trip_in_reference_pixels(build: Path, original, tmp_path: Path) -> None:
    out = _export(build, "mot", tmp_path / "mot")
    lines = (out / "rec1.txt").read_text().splitlines()
    first = lines[0].split(",")
    assert first[:2] == ["1", "1"] and len(first) == 10
    # Vehicle 1 at x = 40 m: reference pixel u = 500, box 45 px wide centred there.
    assert float(first[2]) == pytest.approx(500 - 22.5) and float(first[4]) == pytest.approx(45)
    back = mot.MotExporter().read(out)[0]
    cols = dict.fromkeys(["uRef", "vRef", "xCenter", "yCenter"], 6e-4) | {"frame": 0, "time": 1e-9, "interpolated": 0}
    _same(original.tracks, back.tracks, cols)


def test_csv_round_trip_is_exact(build: Path, original, tmp_path: Path) -> None:
    out = _export(build, "csv", tmp_path / "csv")
    back = CsvExporter().read(out)[0]
    for table in ("tracks", "tracksMeta", "recordingMeta"):
        a, b = getattr(original, table), getattr(back, table)
        assert list(a.columns) == list(b.columns)
        pd.testing.assert_frame_equal(a, b, check_dtype=False, check_exact=True)


def test_two_recordings_get_numbered_files(tmp_path: Path) -> None:
    b = make_build(tmp_path / "two", recordings=("a", "b"))
    files = export_build(b, "highd", tmp_path / "hd")
    assert {f.name[:3] for f in files} == {"01_", "02_"}
    assert [r.recording_id for r in highd.HighdExporter().read(tmp_path / "hd")] == ["a", "b"]


# ------------------------------------------------------------------ safety


def test_foreign_destination_is_refused(build: Path, tmp_path: Path) -> None:
    dest = tmp_path / "mine"
    dest.mkdir()
    (dest / "notes.txt").write_text("keep")
    res = CliRunner().invoke(main, ["export", str(build), "--to", "highd", "--dest", str(dest)])
    assert res.exit_code == 2 and "did not export" in res.output
    assert (dest / "notes.txt").read_text() == "keep"


def test_failed_export_leaves_the_earlier_one(build: Path, tmp_path: Path, monkeypatch) -> None:
    dest = _export(build, "highd", tmp_path / "hd")
    before = (dest / "01_tracks.csv").read_text()

    def boom(self, recordings, folder):
        (folder / "01_tracks.csv").write_text("partial")
        raise InputError("disk on fire")

    monkeypatch.setattr(highd.HighdExporter, "write", boom)
    res = CliRunner().invoke(main, ["export", str(build), "--to", "highd", "--dest", str(dest)])
    assert res.exit_code == 1 and "disk on fire" in res.output
    assert (dest / "01_tracks.csv").read_text() == before
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


def test_newer_schema_build_is_refused(tmp_path: Path) -> None:
    b = make_build(tmp_path / "new")
    manifest = json.loads((b / "rec1" / "manifest.json").read_text())
    manifest["schemaVersions"]["tracks"] = "9.0.0"
    (b / "rec1" / "manifest.json").write_text(json.dumps(manifest))
    res = CliRunner().invoke(main, ["export", str(b), "--to", "csv", "--dest", str(tmp_path / "x")])
    assert res.exit_code == 1 and "9.0.0 is newer" in res.output and "manifest.json" in res.output
    assert not (tmp_path / "x").exists()


def test_real_build_exports_to_every_format(tmp_path: Path) -> None:
    """The tables of an actual build (few nulls filled) export without error."""
    b = make_build(tmp_path / "b")
    t = pq.read_table(b / "rec1" / "tracks.parquet").to_pandas()
    for name in ("laneId", "dhw", "thw", "ttc", *highd.NEIGHBOURS):
        t[name] = np.nan
    from dtdata.validation import schema

    pq.write_table(schema.to_arrow("tracks", t), b / "rec1" / "tracks.parquet")
    for fmt in ("highd", "ind", "ngsim", "mot", "csv"):
        assert export_build(b, fmt, tmp_path / fmt)
    tr = pd.read_csv(tmp_path / "highd" / "01_tracks.csv")
    assert (tr[list(highd.NEIGHBOURS) + ["laneId", "dhw"]] == 0).all().all()


@pytest.mark.parametrize("fmt,name", [("highd", "01_highway.png"), ("ind", "01_background.png")])
def test_site_image_is_the_first_video_frame(tmp_path: Path, fmt: str, name: str) -> None:
    import cv2

    from dtdata.synth.encode import VideoWriter

    b = make_build(tmp_path / "b")
    video = tmp_path / "clip.mp4"
    with VideoWriter(video, (64, 48), FPS) as vw:
        for level in (40, 200):
            vw.write(np.full((48, 64, 3), level, np.uint8))
    manifest = json.loads((b / "rec1" / "manifest.json").read_text())
    manifest["inputs"] = {"video": {"path": "clip.mp4"}}  # relative to where the build ran
    (b / "rec1" / "manifest.json").write_text(json.dumps(manifest))
    files = export_build(b, fmt, tmp_path / "out")
    assert name in [f.name for f in files]
    img = cv2.imread(str(tmp_path / "out" / name))
    assert img.shape == (48, 64, 3) and abs(float(img.mean()) - 40) < 5


def test_synthetic_build_exports_validates_and_reimports(tmp_path: Path) -> None:
    """A real (small) build: every format written, validated and read back to the same rows."""
    from tests.conftest import write_recipe

    synth = {"altitude": 40, "view": "top-down", "resolution": "640x360", "seconds": 2, "density": "moderate", "seed": 5}
    recipe = write_recipe(tmp_path, {"dataset": {"name": "e2e", "output": "out"}, "flights": [{"id": "f1", "synthetic": synth}]})
    res = CliRunner().invoke(main, ["-q", "build", str(recipe)])
    assert res.exit_code == 0, res.output
    build = tmp_path / "out"
    original = read_build(build)[0]
    assert len(original.tracks) > 50
    for fmt in ("highd", "ind", "ngsim", "mot", "csv"):
        dest = _export(build, fmt, tmp_path / fmt)
        if fmt in ("highd", "ind", "ngsim"):
            check = CliRunner().invoke(main, ["validate", "--format", fmt, str(dest)])
            assert check.exit_code == 0, f"{fmt}: {check.output}"
        back = resolve("exporter", fmt)().read(dest)[0]
        if fmt == "ngsim":
            want = ngsim.resample(original.tracks).assign(frame=lambda d: np.round(d.time * 10).astype(int))
            # The centre is placed behind the front point along a heading re-estimated from the path.
            _same(want, back.tracks, {"frame": 0, "xCenter": 0.025, "yCenter": 0.025, "speed": 2e-3})
        else:
            # highD centres add half a rounded size to a rounded corner: two 0.0005 roundings.
            tol = {"csv": 1e-12, "highd": 1.05e-3, "ind": 1e-5, "mot": 6e-4}[fmt]
            _same(original.tracks, back.tracks, {"frame": 0, "xCenter": tol, "yCenter": tol})
    assert (tmp_path / "highd" / "01_highway.png").is_file()
    assert CliRunner().invoke(main, ["validate", str(build)]).exit_code == 0


def test_recording_without_tracks_exports_and_reads_back(tmp_path: Path) -> None:
    b = make_build(tmp_path / "b")
    for t in ("tracks", "tracksMeta"):
        pq.write_table(pq.read_table(b / "rec1" / f"{t}.parquet").slice(0, 0), b / "rec1" / f"{t}.parquet")
    from dtdata.validation import schema

    rec = pq.read_table(b / "rec1" / "recordingMeta.parquet").to_pandas()
    rec[["numTracks", "numCars", "numVans", "numTrucks", "totalDrivenDistance", "totalDrivenTime"]] = 0
    pq.write_table(schema.to_arrow("recordingMeta", rec), b / "rec1" / "recordingMeta.parquet")
    for fmt in ("highd", "ind", "ngsim", "mot", "csv"):
        export_build(b, fmt, tmp_path / fmt)
        back = resolve("exporter", fmt)().read(tmp_path / fmt)[0]
        assert len(back.tracks) == 0 and len(back.tracksMeta) == 0, fmt


def test_a_build_that_breaks_its_schema_is_not_exported(tmp_path: Path) -> None:
    from dtdata.validation import schema

    b = make_build(tmp_path / "b")
    t = pq.read_table(b / "rec1" / "tracks.parquet").to_pandas()
    t.loc[5, "speed"] = -3.0
    pq.write_table(schema.to_arrow("tracks", t), b / "rec1" / "tracks.parquet")
    res = CliRunner().invoke(main, ["export", str(b), "--to", "highd", "--dest", str(tmp_path / "hd")])
    assert res.exit_code == 1 and "breaks its schema" in res.output and "speed 5 minimum" in res.output
    assert not (tmp_path / "hd").exists()
