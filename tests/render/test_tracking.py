"""Box tracking metrics of the report: perfect tracks score 1, errors cost what they should."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from dtdata.render.recording import open_recording
from dtdata.render.tracking import box_tracking_metrics


def _as_tracks(truth: pd.DataFrame) -> pd.DataFrame:
    t = truth[truth.visibility >= 0.99][["frame", "trackId", "bboxLeft", "bboxTop", "bboxWidth", "bboxHeight"]]
    return t.assign(atBorder=False).reset_index(drop=True)


def test_truth_as_tracks_is_perfect_and_an_id_swap_is_counted(small_build: Path) -> None:
    rec = open_recording(small_build / "b")
    truth = pd.read_parquet(rec.truth_path)
    tracks = _as_tracks(truth)
    m = box_tracking_metrics(tracks, truth)
    assert (m["mota"], m["idf1"], m["idSwitches"], m["precision"], m["recall"]) == (1.0, 1.0, 0, 1.0, 1.0)
    # Swap the ids of two vehicles from the middle of the clip on.
    a, b = tracks.trackId.value_counts().index[:2]
    late = tracks.frame >= tracks.frame.median()
    swapped = tracks.copy()
    swapped.loc[late & (tracks.trackId == a), "trackId"] = b
    swapped.loc[late & (tracks.trackId == b), "trackId"] = a
    m2 = box_tracking_metrics(swapped, truth)
    assert m2["idSwitches"] == 2 and m2["idf1"] < 1.0 and m2["recall"] == 1.0
    # Boxes shifted by a box width match nothing.
    shifted = tracks.assign(bboxLeft=tracks.bboxLeft + tracks.bboxWidth)
    assert box_tracking_metrics(shifted, truth)["recall"] == 0.0


def test_the_build_tracks_the_small_flight_well(small_build: Path) -> None:
    rec = open_recording(small_build / "b")
    m = box_tracking_metrics(rec.tracks, pd.read_parquet(rec.truth_path), rec.video_start_frame)
    # Short 3 s tracks at 640x360: vehicles entering lose their first frames (min_hits).
    assert 0.6 < m["mota"] <= 1 and 0.6 < m["idf1"] <= 1 and m["precision"] > 0.8
