"""`dtdata evaluate tracks`: reference values, formats and bad input."""

from __future__ import annotations

import importlib.resources as ir
import json
import zipfile
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner

from dtdata.cli import main
from dtdata.errors import InputError
from dtdata.track.evaluation import evaluate_many, evaluate_tracks
from dtdata.track.hota import hota
from dtdata.track.readers import read_tracks

TUD = Path(str(ir.files("motmetrics"))) / "data"

# py-motmetrics' published values (its test suite) and TrackEval 1.3.0 HOTA.
EXPECTED = {
    "TUD-Campus": dict(idf1=0.557659, idp=0.729730, idr=0.451253, recall=0.582173, precision=0.941441,
                       mota=0.526462, motp=0.277201, num_false_positives=13, num_misses=150, num_switches=7),
    "TUD-Stadtmitte": dict(idf1=0.644619, idp=0.819760, idr=0.531142, recall=0.608997, precision=0.939920,
                           mota=0.564014, motp=0.345904, num_false_positives=45, num_misses=452, num_switches=7),
    "overall": dict(idf1=0.624296, idp=0.799176, idr=0.512211, recall=0.602640, precision=0.940268,
                    mota=0.555116, motp=0.330177, num_false_positives=58, num_misses=602, num_switches=14),
}


def _pair(seq: str):
    return read_tracks(TUD / seq / "gt.txt", "gt"), read_tracks(TUD / seq / "test.txt")


def test_tud_reference_values() -> None:
    res = evaluate_many([_pair("TUD-Campus"), _pair("TUD-Stadtmitte")])
    names = list(res)
    for seq, got in zip(["TUD-Campus", "TUD-Stadtmitte", "overall"], names, strict=True):
        for k, v in EXPECTED[seq].items():
            assert res[got][k] == pytest.approx(v, abs=1e-6), (seq, k)
    campus = res[names[0]]
    assert campus["hota"] == pytest.approx(0.391397, abs=1e-6)
    assert campus["deta"] == pytest.approx(0.418047, abs=1e-6)
    assert campus["assa"] == pytest.approx(0.369121, abs=1e-6)
    assert len(campus["id_switch_frames"]) == 7
    assert campus["id_switch_frames"][0] == {"frame": 23, "gt_id": 5, "pred_id": 11}


def test_hota_perfect_and_swapped() -> None:
    eye = np.eye(2)
    perfect = [(np.array([1, 2]), np.array([5, 6]), eye) for _ in range(10)]
    assert hota(perfect)["hota"] == pytest.approx(1.0)
    # Identities swap half-way: detection stays perfect, association halves.
    swapped = perfect[:5] + [(np.array([1, 2]), np.array([6, 5]), eye) for _ in range(5)]
    h = hota(swapped)
    assert h["deta"] == pytest.approx(1.0)
    assert h["assa"] == pytest.approx(1 / 3)  # each pair overlaps 5 of 15 frames


def _write_mot(path: Path, rows: list[tuple]) -> Path:
    path.write_text("".join(",".join(str(v) for v in r) + "\n" for r in rows))
    return path


def _boxes(n_frames: int = 20, swap_at: int | None = None) -> list[tuple]:
    rows = []
    for f in range(1, n_frames + 1):
        for tid, y in ((1, 10), (2, 200)):
            pid = tid if swap_at is None or f < swap_at else 3 - tid
            rows.append((f, pid, 10 + 5 * f, y, 40, 20, 1, -1, -1, -1))
    return rows


def test_cli_json_and_switch_frames(tmp_path: Path) -> None:
    gt = _write_mot(tmp_path / "gt.txt", _boxes())
    pred = _write_mot(tmp_path / "pred.txt", _boxes(swap_at=11))
    out = tmp_path / "m.json"
    r = CliRunner().invoke(main, ["evaluate", "tracks", "--gt", str(gt), "--pred", str(pred), "--json", str(out)])
    assert r.exit_code == 0, r.output
    assert "id switches" in r.output and "10 (gt 1 -> 2)" in r.output
    m = json.loads(out.read_text())
    assert m["mota"] == pytest.approx(1 - 2 / 40)
    assert m["num_switches"] == 2
    assert m["idf1"] == pytest.approx(0.5)
    assert {"hota", "deta", "assa", "motp", "idp", "idr", "mostly_tracked"} <= set(m)


@pytest.mark.parametrize(
    ("rows", "message"),
    [
        ([(1, 1, 0, 0, 10, 10, 1), (1, 1, 5, 0, 10, 10, 1)], "lines 1, 2: duplicate (frame, id) = (0, 1)"),
        ([(1, 1, 0, 0, 10, 10, 1), (2, 1, 5, 0, -3, 10, 1)], "line 2: negative box size"),
        ([(1, 1, 0, 0, 10, 10, 1), (0, 2, 5, 0, 3, 10, 1)], "line 2: frame -1 (0-based) out of range"),
    ],
)
def test_bad_ground_truth_names_file_and_row(tmp_path: Path, rows: list[tuple], message: str) -> None:
    gt = _write_mot(tmp_path / "gt.txt", rows)
    with pytest.raises(InputError, match=r"gt\.txt") as exc:
        read_tracks(gt, "gt")
    assert message in str(exc.value)


def test_frames_past_the_recording(tmp_path: Path) -> None:
    gt = _write_mot(tmp_path / "gt.txt", [(1, 1, 0, 0, 10, 10, 1), (31, 1, 0, 0, 10, 10, 1)])
    r = CliRunner().invoke(main, ["evaluate", "tracks", "--gt", str(gt), "--pred", str(gt), "--num-frames", "30"])
    assert r.exit_code == 1
    assert "gt.txt" in r.output and "line 2: frame 30 (0-based) out of range; expected 0..29" in r.output


def test_cvat_xml_and_mot_zip_read_the_same_tracks(tmp_path: Path) -> None:
    xml = ["<annotations><version>1.1</version><meta><task><size>20</size></task></meta>"]
    for tid, y in ((0, 10), (1, 200)):
        xml.append(f'<track id="{tid}" label="car">')
        for f in range(20):
            x = 10 + 5 * (f + 1)
            xml.append(f'<box frame="{f}" outside="0" occluded="0" keyframe="1" xtl="{x}" ytl="{y}" xbr="{x + 40}" ybr="{y + 20}"/>')
        xml.append('<box frame="20" outside="1" occluded="0" keyframe="1" xtl="0" ytl="0" xbr="1" ybr="1"/></track>')
    xml.append("</annotations>")
    (tmp_path / "a.xml").write_text("".join(xml))
    with zipfile.ZipFile(tmp_path / "b.zip", "w") as z:
        z.writestr("gt/gt.txt", "".join(",".join(map(str, r)) + "\n" for r in _boxes()))
        z.writestr("gt/labels.txt", "car\n")
    a, b = read_tracks(tmp_path / "a.xml", "gt"), read_tracks(tmp_path / "b.zip", "pred")
    assert a.num_frames == 20 and len(a.df) == len(b.df) == 40
    m = evaluate_tracks(a, b)
    assert m["idf1"] == pytest.approx(1.0) and m["hota"] == pytest.approx(1.0)


def test_dtdata_tables_on_the_ground(tmp_path: Path) -> None:
    f = np.repeat(np.arange(30), 2)
    tid = np.tile([1, 2], 30)
    x = f * 0.5
    y = np.where(tid == 1, 0.0, 3.5)
    truth = pd.DataFrame({"frame": f, "trackId": tid, "xCenter": x, "yCenter": y})
    pq.write_table(pa.Table.from_pandas(truth), tmp_path / "truth.parquet")
    pred = truth.assign(xCenter=x + 0.4, trackId=tid + 10)
    rec = tmp_path / "rec01"
    rec.mkdir()
    pq.write_table(pa.Table.from_pandas(pred), rec / "tracks.parquet")
    gt_rows, pred_rows = read_tracks(tmp_path / "truth.parquet", "gt"), read_tracks(rec)
    m = evaluate_tracks(gt_rows, pred_rows, space="ground", threshold=1.0)
    assert m["idf1"] == pytest.approx(1.0) and m["motp"] == pytest.approx(0.4)
    assert m["hota"] == pytest.approx(16 / 19)  # similarity 0.8 passes alpha 0.05 ... 0.80
    assert evaluate_tracks(gt_rows, pred_rows, space="ground", threshold=0.3)["idf1"] == 0.0
    with pytest.raises(InputError, match="no pixel boxes"):
        evaluate_tracks(gt_rows, pred_rows, space="image")


def test_ignored_truth_removes_predictions(tmp_path: Path) -> None:
    rows = _boxes()
    gt_rows = [r[:6] + ((0,) if r[1] == 2 else (1,)) + r[7:] for r in rows]
    gt = _write_mot(tmp_path / "gt.txt", gt_rows)
    pred = _write_mot(tmp_path / "pred.txt", rows)
    m = evaluate_tracks(read_tracks(gt, "gt"), read_tracks(pred))
    assert m["num_false_positives"] == 0 and m["num_gt_tracks"] == 1 and m["mota"] == pytest.approx(1.0)


def test_cli_several_sequences_add_overall(tmp_path: Path) -> None:
    args = ["evaluate", "tracks"]
    for seq in ("TUD-Campus", "TUD-Stadtmitte"):
        args += ["--gt", str(TUD / seq / "gt.txt"), "--pred", str(TUD / seq / "test.txt")]
    r = CliRunner().invoke(main, [*args, "--json", str(tmp_path / "m.json")])
    assert r.exit_code == 0, r.output
    assert r.output.splitlines()[0].split()[-1] == "overall"
    m = json.loads((tmp_path / "m.json").read_text())
    assert m["overall"]["idf1"] == pytest.approx(EXPECTED["overall"]["idf1"], abs=1e-6)
    r = CliRunner().invoke(main, [*args[:6], "--gt", str(TUD / "TUD-Stadtmitte" / "gt.txt")])
    assert r.exit_code == 2 and "expected one --gt per --pred" in r.output
