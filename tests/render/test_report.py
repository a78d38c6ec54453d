"""`dtdata report`: a page whose pictures load in headless Chromium, and that marks what is missing."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import tempfile
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner

from dtdata.cli import main
from dtdata.render.report import FILES_DIR

_FLAGS = [
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
]


def _chromium() -> str:
    for name in ("chromium", "chromium-browser", "google-chrome"):
        if shutil.which(name):
            return name
    pytest.skip("headless Chromium not installed (apt-get install chromium; .ci/run installs it)")


def _dom(page: Path) -> str:
    """The page's DOM after load, as headless Chromium sees it."""
    with tempfile.TemporaryDirectory(prefix="dtdata-chromium-") as profile:
        res = subprocess.run(
            [_chromium(), *_FLAGS, f"--user-data-dir={profile}", "--virtual-time-budget=10000",
             "--dump-dom", page.resolve().as_uri()],
            capture_output=True, text=True, timeout=120,
        )
    assert res.returncode == 0, res.stderr[-2000:]
    return res.stdout


def _images(dom: str) -> list[dict[str, str]]:
    return [dict(re.findall(r'([\w-]+)="([^"]*)"', tag)) for tag in re.findall(r"<img [^>]*>", dom)]


@pytest.fixture(scope="module")
def site(small_build: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The report of the small build, written with the CLI into its own folder."""
    out = tmp_path_factory.mktemp("site")
    res = CliRunner().invoke(main, ["report", str(small_build), "--out", str(out), "--clips", "1"])
    assert res.exit_code == 0, res.output
    assert res.output.strip().endswith(str(out / "report.html"))
    return out


def test_report_pictures_load_in_headless_chromium(site: Path) -> None:
    page = site / "report.html"
    dom = _dom(page)
    imgs = _images(dom)
    # Two dataset figures, and per recording a frame and all eight figures.
    assert len(imgs) == 2 + 2 * 9
    assert all(i["data-loaded"] == "1" and int(i["data-natural-width"]) > 300 for i in imgs), imgs
    assert 'data-images-failed="0"' in dom
    assert all(i["src"].startswith(f"{FILES_DIR}/") for i in imgs)
    # One annotated clip per recording, decoded by the browser.
    videos = [dict(re.findall(r'([\w-]+)="([^"]*)"', tag)) for tag in re.findall(r"<video [^>]*>", dom)]
    assert [v["src"] for v in videos] == [f"{FILES_DIR}/a_clip.mp4", f"{FILES_DIR}/b_clip.mp4"]
    assert all(v.get("data-loaded") == "1" and v["data-video-width"] == "640" for v in videos), videos
    html = page.read_text()
    for text in ("Recordings", "Vehicles by class", "Calibration quality", "foundFraction", "valid"):
        assert text in html
    assert "Mean speed by lane" in html and "Mean speed by lane: not available" not in html


def test_a_broken_picture_is_caught_by_the_browser(site: Path, tmp_path: Path) -> None:
    shutil.copytree(site, tmp_path / "copy")
    page = tmp_path / "copy" / "report.html"
    next((tmp_path / "copy" / FILES_DIR).glob("*_speed.png")).unlink()
    dom = _dom(page)
    assert 'data-images-failed="1"' in dom
    assert "1 of 20 pictures did not load" in dom


def test_report_marks_missing_table_moved_video_and_empty_recording(small_build: Path, tmp_path: Path) -> None:
    build = tmp_path / "build"
    shutil.copytree(small_build, build, ignore=shutil.ignore_patterns("report*"))
    (build / "a" / "tracksMeta.parquet").unlink()
    shutil.copytree(build / "b", build / "c")
    m = json.loads((build / "b" / "manifest.json").read_text())
    m["inputs"]["video"]["path"] = "/nowhere/video.mp4"
    (build / "b" / "manifest.json").write_text(json.dumps(m))
    t = pq.read_table(build / "c" / "tracks.parquet")
    pq.write_table(pa.Table.from_batches([], schema=t.schema), build / "c" / "tracks.parquet")
    res = CliRunner().invoke(main, ["-q", "report", str(build), "--clips", "0.5"])
    assert res.exit_code == 0, res.output
    html = (build / "report.html").read_text()
    assert f"a: tracksMeta: {build / 'a' / 'tracksMeta.parquet'} not found" in html
    assert "b: video: /nowhere/video.mp4 (named in manifest.json) not found" in html
    assert "c: no vehicles (the tracks table is empty)" in html
    assert "Speed distribution: not available<br>(no vehicles in this recording)" in html
    assert "Annotated frame: not available<br>(video /nowhere/video.mp4 not found" in html
    assert "Annotated clip: not available<br>(video /nowhere/video.mp4 not found" in html
    assert html.count("<video ") == 2  # a and c still have their video
    assert "failures" in html  # a's schema check fails without tracksMeta
    dom = _dom(build / "report.html")
    assert 'data-images-failed="0"' in dom and all(i["data-loaded"] == "1" for i in _images(dom))


def test_report_of_a_folder_without_recordings_is_an_error(tmp_path: Path) -> None:
    res = CliRunner().invoke(main, ["report", str(tmp_path)])
    assert res.exit_code == 1 and "holds no recording" in res.output
    assert not (tmp_path / "report.html").exists()


def test_rendered_video_plays_in_headless_chromium(small_build: Path, tmp_path: Path) -> None:
    res = CliRunner().invoke(main, ["-q", "render", str(small_build / "a"), "--out", str(tmp_path / "a.mp4"), "--end", "1"])
    assert res.exit_code == 0, res.output
    (tmp_path / "play.html").write_text(
        '<!DOCTYPE html><html><body><video id="v" src="a.mp4" muted preload="auto"></video><script>'
        "var v=document.getElementById('v');"
        "function mark(s){document.body.setAttribute('data-state',s);"
        "document.body.setAttribute('data-width',v.videoWidth);document.body.setAttribute('data-duration',v.duration);}"
        "v.addEventListener('loadeddata',function(){mark('decoded')});"
        "v.addEventListener('error',function(){mark('error '+(v.error&&v.error.code))});"
        "</script></body></html>"
    )
    body = re.search(r"<body[^>]*>", _dom(tmp_path / "play.html")).group(0)
    assert 'data-state="decoded"' in body and 'data-width="640"' in body, body
    assert abs(float(re.search(r'data-duration="([\d.]+)"', body).group(1)) - 1.0) < 0.05
