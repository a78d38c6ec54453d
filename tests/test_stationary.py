"""Stationary vehicles: a parked car beside traffic, a car broken down in a lane, a queue that drives off.

One recording made in code and put through the dataset stage (tables,
lanes, neighbours, recordingMeta), declared lanes along +x: lane 1 at
y = 0, lane 2 at y = 3.5 (3.5 m wide). Then the same rule through a real
build of imported tracks.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

import dtdata
from dtdata.dataset.interactions import annotate
from dtdata.dataset.kinematics import smooth_track
from dtdata.dataset.lanes import Lane, LaneMap
from dtdata.dataset.plausibility import check_motion, check_overlaps
from dtdata.dataset.stationary import STATIONARY_RADIUS_M, is_stationary, stationary_rows
from dtdata.dataset.tables import NEIGHBOUR_COLUMNS, TrackInput, tracks_meta_table, tracks_table
from dtdata.geometry.calibrate import fit_homography
from dtdata.recipe import load_recipe
from dtdata.stages.tables import lanes_and_neighbours, recording_meta
from dtdata.types import FrameTransform
from dtdata.validation import schema
from dtdata.validation.engine import Report
from dtdata.video.decode import VideoInfo
from tests import tables_factory
from tests.conftest import square_gcps, write_recipe

FPS = 10.0
N = 80  # 8 s
T = np.arange(N) / FPS
LENGTH, WIDTH = 4.5, 1.8
# Ids: A drives lane 1; P and P2 are parked beside the road (P 0.2 m outside
# lane 1, jittering across its edge); S is broken down in lane 2 and F waits
# behind it; Q queues in lane 1 for 4 s, then drives off.
A, P, P2, S, F, Q = 1, 2, 3, 4, 5, 6


def _positions(rng: np.random.Generator) -> dict[int, np.ndarray]:
    """Measured ground positions (N, 2) of every vehicle, with detection noise."""
    t = T
    x_q = 100.0 + np.where(t > 4.0, (t - 4.0) ** 2, 0.0)
    x_f = 10.0 + 10.0 * t - 0.625 * t**2  # brakes from 10 m/s to stop at x = 50 at 8 s
    true = {
        A: np.stack([-50.0 + 15.0 * t, np.zeros(N)], 1),
        P: np.stack([np.full(N, 30.0), -1.95 + 0.2 * np.sin(2 * np.pi * t / 4.0)], 1),
        P2: np.stack([np.full(N, 30.5), np.full(N, -4.2)], 1),
        S: np.stack([np.full(N, 60.0), np.full(N, 3.5)], 1),
        F: np.stack([x_f, np.full(N, 3.5)], 1),
        Q: np.stack([x_q, np.zeros(N)], 1),
    }
    return {k: v + rng.normal(0.0, 0.05, v.shape) for k, v in true.items()}


def _inputs(seed: int = 3) -> list[TrackInput]:
    frames = np.arange(N)
    out = []
    for tid, xy in _positions(np.random.default_rng(seed)).items():
        kin = smooth_track(frames, xy, FPS)
        px = np.stack([kin.x * 10, -kin.y * 10], 1)
        boxes = np.concatenate([px - [22.5, 9.0], px + [22.5, 9.0]], 1)
        false = np.zeros(N, bool)
        out.append(TrackInput(tid, kin, boxes, px, LENGTH, WIDTH, false, false))
    return out


@pytest.fixture(scope="module")
def flight_and_cal(tmp_path_factory: pytest.TempPathFactory):  # noqa: ANN201
    folder = tmp_path_factory.mktemp("stationary")
    lanes = {
        "space": "ground",
        "centerlines": [
            {"id": 1, "points": [[-100.0, 0.0], [200.0, 0.0]], "width": 3.5},
            {"id": 2, "points": [[-100.0, 3.5], [200.0, 3.5]], "width": 3.5},
        ],
    }
    recipe = load_recipe(
        write_recipe(
            folder,
            {
                "dataset": {"name": "standing", "output": "out"},
                "flights": [
                    {"id": "f1", "video": "clip.mp4", "altitude": 50, "view": "top-down", "gcps": square_gcps(),
                     "lanes": lanes},
                ],
            },
        )
    )
    gcps = square_gcps()
    cal = fit_homography([g["pixel"] for g in gcps], [g["world"] for g in gcps])
    return recipe, recipe.flights[0], cal


@pytest.fixture(scope="module")
def built(flight_and_cal) -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame, LaneMap]:  # noqa: ANN001
    recipe, flight, cal = flight_and_cal
    inputs = _inputs()
    tracks = tracks_table(inputs, FPS)
    meta = tracks_meta_table(inputs, FPS)
    tracks, meta, lane_map = lanes_and_neighbours(flight, cal, inputs, tracks, meta, FPS)
    info = VideoInfo(Path("clip.mp4"), 1200, 700, FPS, N, "h264")
    transforms = [FrameTransform(i, np.eye(3), 100, 0.1) for i in range(N)]
    rec = recording_meta(recipe, flight, info, cal, meta, tracks, transforms, 0)
    return tracks, meta.set_index("trackId"), rec, lane_map


def test_the_stationary_flag_follows_the_radius(built) -> None:  # noqa: ANN001
    _, meta, rec, _ = built
    assert STATIONARY_RADIUS_M == 1.0
    assert meta["stationary"].to_dict() == {A: False, P: True, P2: True, S: True, F: False, Q: False}
    # The queued car stood still for half its track, then drove 16 m: not stationary.
    assert meta.loc[Q, "minSpeed"] < 0.3 and meta.loc[Q, "traveledDistance"] > 10
    assert int(rec.loc[0, "numStationaryVehicles"]) == 3
    # The rule itself: the largest distance from the median position, over a track of at least 2 s.
    assert is_stationary(np.array([0.0, 0.9, -0.5]), np.zeros(3), duration_s=3.0)
    assert not is_stationary(np.array([0.0, 1.1, -0.5]), np.zeros(3), duration_s=3.0)
    assert not is_stationary(np.array([0.0, 1.2]), np.zeros(2), duration_s=0.08)  # two frames of a fast car
    ids, t = np.array([7, 7, 8, 8, 9, 9]), np.array([0, 2.5, 0, 2.5, 0, 0.04])
    x = np.array([0, 0.5, 0, 3.0, 0, 1.2])
    assert stationary_rows(ids, t, x, np.zeros(6)).tolist() == [True, True, False, False, False, False]


def test_parked_cars_off_the_lanes_get_no_lane_and_are_nobodys_neighbour(built) -> None:  # noqa: ANN001
    tracks, meta, _, lane_map = built
    by = dict(tuple(tracks.groupby("trackId")))
    # P's smoothed centre crosses into lane 1 on some rows; its median lies outside every lane.
    assert (by[P]["yCenter"] > -1.75).any()
    for parked in (P, P2):
        rows = by[parked]
        assert rows["laneId"].isna().all() and rows["distanceAlong"].isna().all()
        assert rows[list(NEIGHBOUR_COLUMNS)].isna().all().all()
        assert rows["dhw"].isna().all()
        assert meta.loc[parked, "numLaneChanges"] == 0
        for col in NEIGHBOUR_COLUMNS:
            assert not (tracks[col] == parked).any(), col
    # Parked cars make 2 of 6 tracks: outside the declared lanes, but no warning that the lanes miss the road.
    assert lane_map.warnings == []
    # The car driving past keeps its lane.
    assert (by[A]["laneId"] == 1).all()


def test_parked_cars_raise_no_flag_meant_for_driving_vehicles(built) -> None:  # noqa: ANN001
    tracks, meta, _, _ = built
    by = dict(tuple(tracks.groupby("trackId")))
    # Their heading is noise (spread over the whole circle) ...
    assert np.ptp(by[P2]["heading"]) > 90
    for parked in (P, P2):
        # ... yet no speed flag (zero speed), no overlap with each other or the car passing 0.15 m away.
        assert not meta.loc[parked, "flagSpeedOutOfRange"]
        assert not meta.loc[parked, "flagOverlap"]
        assert not by[parked]["implausibleMotion"].any()
    assert not meta["flagOverlap"].any()
    # The queued car, standing for half its track (mean speed 7 km/h), is flagged as before.
    assert meta.loc[Q, "flagSpeedOutOfRange"]


def test_a_car_broken_down_in_a_lane_keeps_its_lane_and_leads_the_one_behind(built) -> None:  # noqa: ANN001
    tracks, meta, _, _ = built
    by = {k: v.set_index("frame") for k, v in tracks.groupby("trackId")}
    s, f = by[S], by[F]
    assert (s["laneId"] == 2).all() and (f["laneId"] == 2).all()
    assert (f["precedingId"] == S).all() and (s["followingId"] == F).all()
    # dhw = s(S) - s(F) - (L_S + L_F) / 2, here 60 - 50 - 4.5 = 5.5 m at the end.
    expected = s["distanceAlong"] - f["distanceAlong"] - LENGTH
    assert np.allclose(f["dhw"], expected)
    assert f["dhw"].iloc[-1] == pytest.approx(5.5, abs=0.3)
    assert meta.loc[F, "minDHW"] == pytest.approx(f["dhw"].min())
    # F closes in on a standing car: ttc = dhw / its own speed while it moves.
    moving = f["lonVelocity"] > 1.0
    assert np.allclose(f.loc[moving, "ttc"], f.loc[moving, "dhw"] / (f.loc[moving, "lonVelocity"] - s.loc[moving, "lonVelocity"]))
    assert s["thw"].isna().all()  # S does not move forward


def test_a_queued_car_that_drives_off_is_treated_as_traffic(built) -> None:  # noqa: ANN001
    tracks, _, _, _ = built
    by = {k: v.set_index("frame") for k, v in tracks.groupby("trackId")}
    q, a = by[Q], by[A]
    assert (q["laneId"] == 1).all()
    assert (a["precedingId"] == Q).all() and (q["followingId"] == A).all()


def test_stationary_rows_with_lanes_given_directly() -> None:
    """annotate: a stationary track outside every lane stays off the lanes; a moving one crossing the edge does not."""
    lanes = LaneMap([Lane(1, np.array([[-100.0, 0.0], [100.0, 0.0]]), 3.5)], "declared")
    y = np.array([-1.9, -1.6, -1.9, -1.6, -1.9])  # jitters across the lane edge at -1.75
    t = pd.DataFrame({"frame": np.arange(5), "trackId": 7, "xCenter": 0.0, "yCenter": y, "xVelocity": 0.0,
                      "yVelocity": 0.0, "xAcceleration": 0.0, "yAcceleration": 0.0, "heading": 0.0})
    standing, _ = annotate(t, lanes, {7: 4.5}, FPS, stationary={7})
    assert standing["laneId"].isna().all()
    plain, _ = annotate(t, lanes, {7: 4.5}, FPS)
    assert plain["laneId"].notna().any()


def test_validation_leaves_a_standing_vehicle_alone() -> None:
    rng = np.random.default_rng(0)
    n = 50
    rows = []
    for tid, x0, y0, heading in ((1, 0.0, 0.0, None), (2, 0.0, 2.2, None), (3, 40.0, 0.0, 0.0), (4, 40.3, 0.1, 0.0)):
        rows.append(pd.DataFrame({
            "trackId": tid, "frame": np.arange(n), "time": np.arange(n) / 25.0,
            # Raw positions with 5 cm noise: their derivative is about 2 m/s at 25 fps.
            "x": x0 + rng.normal(0, 0.05, n), "y": y0 + rng.normal(0, 0.05, n), "speed": 0.0,
            "length": LENGTH, "width": WIDTH,
            "heading": np.radians(rng.uniform(-180, 180, n)) if heading is None else heading,
        }))  # fmt: skip
    c = pd.concat(rows, ignore_index=True)
    c["row"] = np.arange(len(c))
    report = Report()
    check_motion(report, "t", c, speed_column="speed")
    check_overlaps(report, "t", c, "x")
    # No speed-mismatch for the standing vehicles; the two parked side by side (gap 0.4 m)
    # do not overlap whatever their noisy headings; two tracks on one car (3 and 4) still do.
    assert report.by_rule() == {"overlap": 1}
    assert "tracks 3 and 4 overlap" in report.failures[0].message
    # A moving track with a speed in the wrong unit is still caught.
    moving = c[c.trackId == 1].assign(x=lambda d: np.arange(n) * 0.8, speed=20.0 * 3.6)
    r2 = Report()
    check_motion(r2, "t", moving, speed_column="speed")
    assert r2.by_rule() == {"speed-mismatch": 1}


def _old_build(root: Path) -> Path:
    """A build written with schemas 1.0.0: no stationary, no numStationaryVehicles."""
    build = tables_factory.make_build(root)
    folder = build / "rec1"
    for table, col in (("tracksMeta", "stationary"), ("recordingMeta", "numStationaryVehicles")):
        t = pq.read_table(folder / f"{table}.parquet").drop_columns([col])
        meta = dict(t.schema.metadata) | {b"dtdata.schema_version": b"1.0.0"}
        pq.write_table(t.replace_schema_metadata(meta), folder / f"{table}.parquet")
    manifest = json.loads((folder / "manifest.json").read_text())
    manifest["schemaVersions"] = {"tracks": "1.0.0", "tracksMeta": "1.0.0", "recordingMeta": "1.0.0"}
    (folder / "manifest.json").write_text(json.dumps(manifest))
    return build


def test_tables_written_before_the_column_still_validate_and_export(tmp_path: Path) -> None:
    from dtdata.formats._common import export_build

    build = _old_build(tmp_path / "old")
    report = dtdata.validate(build)
    assert report.ok, report.to_text()
    assert "missing-column" not in report.by_rule()
    for fmt in ("highd", "csv"):
        export_build(build, fmt, tmp_path / fmt)
    marker = json.loads((tmp_path / "highd" / "export.json").read_text())
    assert marker["recordings"][0]["numStationaryVehicles"] is None
    assert "stationary" not in pd.read_csv(tmp_path / "csv" / "rec1" / "tracksMeta.csv").columns
    # A table that says it is of 1.1.0 must have the column.
    folder = build / "rec1"
    t = pq.read_table(folder / "tracksMeta.parquet")
    meta = dict(t.schema.metadata) | {b"dtdata.schema_version": schema.schema_version("tracksMeta").encode()}
    pq.write_table(t.replace_schema_metadata(meta), folder / "tracksMeta.parquet")
    rules = dtdata.validate(build).by_rule()
    assert rules.get("missing-column") == 1


def test_a_wrong_count_of_stationary_vehicles_is_reported(tmp_path: Path) -> None:
    build = tables_factory.make_build(tmp_path / "b")
    path = build / "rec1" / "recordingMeta.parquet"
    rec = pq.read_table(path).to_pandas().assign(numStationaryVehicles=2)
    pq.write_table(schema.to_arrow("recordingMeta", rec), path)
    report = dtdata.validate(build)
    assert [f.column for f in report.failures if f.rule == "count-mismatch"] == ["numStationaryVehicles"]


# --------------------------------------------------------------------------- through a build


def _mot_line(frame: int, tid: int, u: float, v: float) -> str:
    return f"{frame + 1},{tid},{u - 22.5:.2f},{v - 9.0:.2f},45,18,1,1,1\n"


@pytest.fixture(scope="module")
def tracks_build(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """3 s at 10 fps of imported tracks (no video): four cars on two lanes, one parked beside the road."""
    folder = tmp_path_factory.mktemp("standing-build")
    lines = []
    for f in range(30):
        for tid, (u0, v, du) in {1: (100, 300, 12), 2: (300, 300, 12), 3: (150, 335, 10), 4: (400, 335, 10)}.items():
            lines.append(_mot_line(f, tid, u0 + du * f, v))
        lines.append(_mot_line(f, 5, 600, 390))  # 39 m from the x axis: 1.5 lanes beyond the outer one
    (folder / "gt.txt").write_text("".join(lines))
    recipe = write_recipe(
        folder,
        {
            "dataset": {"name": "standing", "output": "build"},
            "flights": [
                {"id": "r1", "tracks": {"path": "gt.txt", "format": "mot"}, "frame_size": [1200, 700], "fps": 10,
                 "altitude": 50, "view": "top-down", "gcps": square_gcps()},
            ],
        },
    )
    dtdata.build(recipe)
    return folder / "build"


def test_a_parked_car_through_a_build(tracks_build: Path, tmp_path: Path) -> None:
    from dtdata.formats._common import export_build
    from dtdata.render.report import write_report

    tracks, meta, rec = dtdata.load(tracks_build / "r1")
    standing = meta.set_index("trackId")["stationary"]
    assert standing.sum() == 1 and int(rec.loc[0, "numStationaryVehicles"]) == 1
    parked = int(standing.idxmax())
    rows = tracks[tracks.trackId == parked]
    assert rows["laneId"].isna().all()
    assert tracks.loc[tracks.trackId != parked, "laneId"].notna().all()
    for col in NEIGHBOUR_COLUMNS:
        assert not (tracks[col] == parked).any(), col
    assert not meta.set_index("trackId").loc[parked, ["flagSpeedOutOfRange", "flagOverlap"]].any()
    assert dtdata.validate(tracks_build).ok
    page = write_report(tracks_build, tmp_path / "site").read_text()
    assert "5 vehicles, 1 stationary vehicle." in page
    export_build(tracks_build, "highd", tmp_path / "highd")
    assert json.loads((tmp_path / "highd" / "export.json").read_text())["recordings"][0]["numStationaryVehicles"] == 1
    header = (tmp_path / "highd" / "01_tracksMeta.csv").read_text().splitlines()[0]
    assert "stationary" not in header.lower()
