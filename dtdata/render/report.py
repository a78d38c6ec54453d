"""One HTML page per build: recordings, counts, flags, calibration, accuracy, pictures.

:func:`write_report` reads every recording of a build leniently (see
:mod:`dtdata.render.recording`), draws the standard figures and one
annotated still per recording, and writes ``report.html`` with its
pictures in ``report_files/`` beside it. A missing table, a moved video or
an empty recording does not stop it: the page says what is missing where
the figure or number would be. Tracking accuracy is given where the
recording's ground truth (from a synthetic flight) is at hand.

The page carries a few lines of JavaScript that record, for every picture,
whether it loaded (``data-loaded`` and ``data-natural-width`` on each
``img``) and show a warning when one did not, so a broken page is visible
to a reader and checkable by a headless browser.

Example:
    >>> write_report("build/demo")  # doctest: +SKIP
    PosixPath('build/demo/report.html')
"""

from __future__ import annotations

import html
import json
import logging
import os
import shutil
import uuid
from collections.abc import Callable
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from dtdata import __version__
from dtdata.building.output import write_text_atomic
from dtdata.errors import DtdataError, OutputError
from dtdata.evaluate import MIN_TRACK_SECONDS
from dtdata.render.plots import Plot, plot_recordings
from dtdata.render.recording import Recording, dataset_recordings

__all__ = ["write_report", "REPORT_FILE", "FILES_DIR"]

log = logging.getLogger(__name__)

REPORT_FILE = "report.html"
FILES_DIR = "report_files"

_CLASSES = ("car", "van", "truck", "bus", "motorcycle", "bicycle", "person", "unknown")
_ROW_FLAGS = ("atBorder", "registrationDegraded", "implausibleMotion", "interpolated")

_CSS = """
body{font-family:system-ui,sans-serif;margin:2em auto;max-width:1200px;color:#222;padding:0 1em}
table{border-collapse:collapse;margin:.5em 0 1.5em}th,td{border:1px solid #ccc;padding:.25em .6em;text-align:right}
th{background:#f2f2f2}td:first-child,th:first-child{text-align:left}
.missing{background:#fff3cd;border:1px solid #e0c36c;padding:.4em .8em;margin:.4em 0}
.bad{color:#b00020}.good{color:#1b7f3b}
figure{display:inline-block;margin:.4em;vertical-align:top;width:560px}figure img{width:100%}
figcaption{font-size:.9em;color:#555}
.absent{width:560px;height:120px;display:inline-flex;align-items:center;justify-content:center;
background:#f7f7f7;border:1px dashed #bbb;color:#777;margin:.4em;vertical-align:top;text-align:center}
#img-warning{display:none}.wide{overflow-x:auto}
"""

_JS = """
function dtdataCheckImages(){
  var imgs=document.querySelectorAll('img'),bad=0;
  imgs.forEach(function(i){
    var ok=i.complete&&i.naturalWidth>0;
    i.setAttribute('data-loaded',ok?'1':'0');i.setAttribute('data-natural-width',String(i.naturalWidth));
    if(!ok)bad++;});
  document.body.setAttribute('data-images',String(imgs.length));
  document.body.setAttribute('data-images-failed',String(bad));
  var w=document.getElementById('img-warning');
  if(bad){w.style.display='block';w.textContent=bad+' of '+imgs.length+' pictures did not load.';}
}
window.addEventListener('load',dtdataCheckImages);
document.addEventListener('DOMContentLoaded',function(){
  document.querySelectorAll('video').forEach(function(v){
    v.addEventListener('loadeddata',function(){v.setAttribute('data-loaded','1');
      v.setAttribute('data-video-width',String(v.videoWidth));});
    v.addEventListener('error',function(){v.setAttribute('data-loaded','0');});});
});
"""


def _e(x: Any) -> str:
    return html.escape(str(x))


def _num(x: Any, fmt: str = "{:.2f}") -> str:
    if x is None:
        return "&ndash;"
    try:
        f = float(x)
    except (TypeError, ValueError):
        return _e(x)
    if not np.isfinite(f):
        return "&ndash;"
    return fmt.format(f)


def _table(head: list[str], rows: list[list[str]]) -> str:
    th = "".join(f"<th>{h}</th>" for h in head)
    body = "".join("<tr>" + "".join(f"<td>{c}</td>" for c in r) + "</tr>" for r in rows)
    return f'<div class="wide"><table><tr>{th}</tr>{body}</table></div>'


def _meta(rec: Recording, col: str) -> Any:
    m = rec.recordingMeta
    if m is None or not len(m) or col not in m:
        return None
    v = m[col].iloc[0]
    return None if v is None or (isinstance(v, float) and np.isnan(v)) else v


def _overview(recs: list[Recording]) -> str:
    rows = []
    for r in recs:
        reg = (r.manifest or {}).get("registration") or {}
        rows.append([
            _e(r.recording_id),
            _e(_meta(r, "locationId") or "&ndash;"),
            _num(_meta(r, "duration"), "{:.1f}"),
            _num(_meta(r, "numFrames"), "{:.0f}"),
            _num(r.fps, "{:g}"),
            f"{_meta(r, 'frameWidth')}x{_meta(r, 'frameHeight')}" if _meta(r, "frameWidth") else "&ndash;",
            _e(_meta(r, "view") or "&ndash;"),
            _num(_meta(r, "altitude"), "{:g}"),
            _num(len(r.tracksMeta) if r.tracksMeta is not None else None, "{:.0f}"),
            _num(_meta(r, "numDegradedFrames"), "{:.0f}"),
            _num(reg.get("medianErrorPx"), "{:.3f}"),
            '<span class="good">found</span>' if r.video_path and r.video_path.is_file()
            else '<span class="bad">missing</span>',
        ])
    head = ["recording", "location", "duration (s)", "frames", "fps", "size (px)", "view", "altitude (m)",
            "tracks", "degraded frames", "registration error (px, median)", "video"]
    return _table(head, rows)


def _stationary(rec: Recording) -> int | None:
    """Stationary vehicles of a recording (tracksMeta.stationary); None when its tables predate the column."""
    m = rec.tracksMeta
    if m is None or "stationary" not in m:
        return None
    return int(m["stationary"].eq(True).sum())


def _stationary_total(recs: list[Recording]) -> str:
    """"N stationary vehicles" over the build, or why the number is not known."""
    counts = [_stationary(r) for r in recs]
    known = [n for n in counts if n is not None]
    if not known:
        return "stationary vehicles not recorded (tables from before tracksMeta.stationary)"
    n = sum(known)
    text = f"{n} stationary vehicle{'' if n == 1 else 's'}"
    return text if len(known) == len(counts) else f"{text} (in {len(known)} of {len(counts)} recordings)"


def _counts(recs: list[Recording]) -> str:
    present = [c for c in _CLASSES if any(
        r.tracksMeta is not None and (r.tracksMeta["class"] == c).any() for r in recs)]
    rows, total = [], dict.fromkeys(present, 0)
    standing = 0
    for r in recs:
        if r.tracksMeta is None:
            rows.append([_e(r.recording_id)] + ['<span class="bad">no tracksMeta</span>'] * (max(1, len(present)) + 1))
            continue
        vc = r.tracksMeta["class"].value_counts()
        row = [_e(r.recording_id)]
        for c in present:
            row.append(str(int(vc.get(c, 0))))
            total[c] += int(vc.get(c, 0))
        n = _stationary(r)
        row.append("&ndash;" if n is None else str(n))
        standing += n or 0
        rows.append(row)
    rows.append(["<b>all</b>"] + [f"<b>{total[c]}</b>" for c in present] + [f"<b>{standing}</b>"])
    return _table((["recording"] + present if present else ["recording", "(no vehicles)"]) + ["stationary"], rows)


def _flags(recs: list[Recording], reports: dict[str, Any]) -> str:
    flag_cols = sorted({c for r in recs if r.tracksMeta is not None for c in r.tracksMeta.columns if c.startswith("flag")})
    rows = []
    for r in recs:
        row = [_e(r.recording_id)]
        for c in flag_cols:
            m = r.tracksMeta
            row.append(str(int(m[c].fillna(False).astype(bool).sum())) if m is not None and c in m else "&ndash;")
        for c in _ROW_FLAGS:
            t = r.tracks
            if t is None or c not in t or not len(t):
                row.append("&ndash;")
            else:
                row.append(f"{100 * t[c].fillna(False).astype(bool).mean():.1f} %")
        rep = reports.get(r.recording_id)
        if rep is None:
            row.append("&ndash;")
        elif rep.ok:
            row.append('<span class="good">valid</span>')
        else:
            first = _e(str(rep.failures[0])) if rep.failures else ""
            row.append(f'<span class="bad">{rep.count} failures</span><br><small>{first}</small>')
        rows.append(row)
    head = ["recording"] + [f"{c} (tracks)" for c in flag_cols] + [f"{c} (rows)" for c in _ROW_FLAGS] + ["schema"]
    return _table(head, rows)


def _calibration(recs: list[Recording]) -> str:
    rows = []
    for r in recs:
        res = r.calibration.get("residualsM")
        if not res:
            rows.append([_e(r.recording_id), '<span class="bad">no calibration recorded</span>', "", "", ""])
            continue
        a = np.asarray(res, float)
        rows.append([_e(r.recording_id), str(len(a)), _num(np.sqrt(np.mean(a**2)) * 100, "{:.2f}"),
                     _num(a.max() * 100, "{:.2f}"), _num(_meta(r, "gcpRmse"), "{:.4f}")])
    return _table(["recording", "GCPs", "RMSE (cm)", "largest residual (cm)", "recordingMeta.gcpRmse (m)"], rows)


def _accuracy(recs: list[Recording]) -> str:
    import pyarrow as pa
    import pyarrow.parquet as pq

    from dtdata.evaluate import evaluate_kinematics
    from dtdata.render.tracking import box_tracking_metrics

    keys = [("trueVehicles", "{:.0f}"), ("foundVehicles", "{:.0f}"), ("foundFraction", "{:.3f}"),
            ("positionErrorMedianM", "{:.3f}"), ("speedErrorMedianKmh", "{:.2f}"),
            ("speedErrorP95Kmh", "{:.2f}"), ("headingErrorMedianDeg", "{:.2f}")]
    box_keys = [("mota", "{:.3f}"), ("idf1", "{:.3f}"), ("idSwitches", "{:.0f}"),
                ("precision", "{:.3f}"), ("recall", "{:.3f}")]
    rows, notes = [], []
    for r in recs:
        truth = r.truth_path
        if truth is None:
            notes.append(f"{_e(r.recording_id)}: no ground truth (not a synthetic flight)")
            continue
        if not truth.is_file():
            notes.append(f"{_e(r.recording_id)}: ground truth {_e(truth)} not found")
            continue
        if r.tracks is None or r.recordingMeta is None:
            notes.append(f"{_e(r.recording_id)}: tables missing, accuracy not computed")
            continue
        try:
            m = evaluate_kinematics(r.folder, truth, min_track_seconds=MIN_TRACK_SECONDS)
            m |= box_tracking_metrics(r.tracks, pq.read_table(truth).to_pandas(), r.video_start_frame)
        except (DtdataError, KeyError, ValueError, OSError, pa.ArrowException) as exc:
            notes.append(f"{_e(r.recording_id)}: accuracy not computed ({_e(exc)})")
            continue
        rows.append([_e(r.recording_id)] + [_num(m.get(k), f) for k, f in keys + box_keys])
    head = ["recording"] + [k for k, _ in keys] + [k for k, _ in box_keys]
    out = _table(head, rows) if rows else ""
    out += "".join(f'<p class="missing">{n}</p>' for n in notes)
    return out or "<p>No recording has ground truth.</p>"


def _figure(p: Plot, files: Path) -> str:
    if p.path is None:
        return f'<div class="absent">{_e(p.title)}: not available<br>({_e(p.note)})</div>'
    rel = f"{FILES_DIR}/{p.path.name}"
    return f'<figure><img src="{_e(rel)}" alt="{_e(p.title)}"><figcaption>{_e(p.title)}</figcaption></figure>'


def _still(rec: Recording, files: Path) -> Plot:
    title = "Annotated frame"
    if rec.tracks is None:
        return Plot("frame", title, rec.recording_id, None, "no tracks table")
    video = rec.video_path
    if video is None or not video.is_file():
        return Plot("frame", title, rec.recording_id, None,
                    f"video {video} not found; it may have moved" if video else "no video named in manifest.json")
    from dtdata.render.video import render_video

    n = rec.num_frames or 1
    # The frame with the most vehicles in view, for a telling picture.
    frame = int(rec.tracks["frame"].value_counts().idxmax()) if len(rec.tracks) else n // 2
    path = files / f"{rec.recording_id}_frame.png"
    try:
        render_video(rec.folder, path, start=frame / (rec.fps or 30.0), scale=min(1.0, 1280 / max(1, int(_meta(rec, "frameWidth") or 1280))))
    except DtdataError as exc:
        return Plot("frame", title, rec.recording_id, None, str(exc))
    return Plot("frame", f"{title} (frame {frame})", rec.recording_id, path)


def _clip(rec: Recording, files: Path, seconds: float, still: Plot) -> str:
    """A short annotated clip around the still's frame, as a <video> element (or why there is none)."""
    if still.path is None:
        return f'<div class="absent">Annotated clip: not available<br>({_e(still.note)})</div>'
    from dtdata.render.video import render_video

    fps = rec.fps or 30.0
    n = rec.num_frames or 1
    centre = int(rec.tracks["frame"].value_counts().idxmax()) if rec.tracks is not None and len(rec.tracks) else 0
    start = max(0.0, min(centre / fps - seconds / 2, n / fps - seconds))
    width = int(_meta(rec, "frameWidth") or 960)
    path = files / f"{rec.recording_id}_clip.mp4"
    try:
        r = render_video(rec.folder, path, start=start, end=start + seconds, scale=min(1.0, 960 / max(1, width)))
    except DtdataError as exc:
        return f'<div class="absent">Annotated clip: not available<br>({_e(exc)})</div>'
    return (
        f'<figure><video controls muted preload="auto" src="{FILES_DIR}/{_e(path.name)}" '
        f'width="{r.width}"></video><figcaption>Annotated clip, {start:.1f} to {start + r.frames / fps:.1f} s '
        f"(<code>dtdata render {_e(rec.folder)} --start {start:.1f} --end {start + seconds:.1f}</code>)"
        "</figcaption></figure>"
    )


def _dataset_name(build: Path, recs: list[Recording]) -> str:
    marker = build / ".dtdata-build.json"
    if marker.is_file():
        try:
            return str(json.loads(marker.read_text()).get("dataset") or build.name)
        except ValueError:
            pass
    names = {str(_meta(r, "datasetName")) for r in recs if _meta(r, "datasetName")}
    return names.pop() if len(names) == 1 else build.name


def write_report(
    build: str | Path,
    out: str | Path | None = None,
    progress: Callable[[int, int], None] | None = None,
    clip_seconds: float = 0.0,
) -> Path:
    """Write the HTML report of a build.

    Args:
        build: A build folder (the output of ``dtdata build``).
        out: Folder for ``report.html`` and ``report_files/``; default: ``build``.
        progress: Optional callback ``(recordings done, recordings total)``.
        clip_seconds: When above 0, each recording also gets an annotated
            H.264 clip of this many seconds (at most 960 px wide) around
            its busiest frame.

    Returns:
        The path of ``report.html``.

    Raises:
        InputError: ``build`` is not a build folder or holds no recording.
        OutputError: ``out`` cannot be written.
    """
    from dtdata.validation.engine import validate_recording

    build = Path(build)
    recs = dataset_recordings(build)
    out = Path(out) if out is not None else build
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"{out}: cannot create the report folder: {exc.strerror}") from None
    staging = out / f".{FILES_DIR}-{uuid.uuid4().hex[:8]}"
    try:
        staging.mkdir()
        figures = plot_recordings(recs, staging)
        stills = {}
        clips: dict[str, str] = {}
        reports = {}
        for i, r in enumerate(recs):
            stills[r.recording_id] = _still(r, staging)
            if clip_seconds > 0:
                clips[r.recording_id] = _clip(r, staging, clip_seconds, stills[r.recording_id])
            reports[r.recording_id] = validate_recording(r.folder)
            if progress is not None:
                progress(i + 1, len(recs))
        page = _page(build, recs, figures, stills, reports, staging, clips)
        _swap_in(staging, out / FILES_DIR)
    except OSError as exc:
        raise OutputError(f"{out}: cannot write the report: {exc}") from None
    finally:
        if staging.exists():
            shutil.rmtree(staging, ignore_errors=True)
    target = out / REPORT_FILE
    try:
        write_text_atomic(target, page)
    except OSError as exc:
        raise OutputError(f"{target}: cannot write the report: {exc.strerror}") from None
    return target


def _swap_in(staging: Path, target: Path) -> None:
    trash = target.with_name(f".{target.name}-old-{uuid.uuid4().hex[:8]}")
    if target.exists():
        os.replace(target, trash)
    os.replace(staging, target)
    shutil.rmtree(trash, ignore_errors=True)


def _page(
    build: Path,
    recs: list[Recording],
    figures: list[Plot],
    stills: dict[str, Plot],
    reports: dict[str, Any],
    files: Path,
    clips: dict[str, str] | None = None,
) -> str:
    name = _dataset_name(build, recs)
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>{_e(name)}: dtdata report</title><style>{_CSS}</style><script>{_JS}</script></head><body>",
        f"<h1>{_e(name)}</h1>",
        f"<p>Build <code>{_e(build)}</code>, {len(recs)} recording(s), "
        f"{sum(len(r.tracksMeta) for r in recs if r.tracksMeta is not None)} vehicles, "
        f"{_stationary_total(recs)}. Report written "
        f"{datetime.now(UTC).isoformat(timespec='seconds')} by dtdata {_e(__version__)}.</p>",
        '<p id="img-warning" class="missing"></p>',
    ]
    missing = [(r.recording_id, m) for r in recs for m in r.missing]
    empty = [r.recording_id for r in recs if r.tracks is not None and not len(r.tracks)]
    if missing or empty:
        parts.append("<h2>Missing</h2>")
        parts += [f'<p class="missing">{_e(rid)}: {_e(m)}</p>' for rid, m in missing]
        parts += [f'<p class="missing">{_e(rid)}: no vehicles (the tracks table is empty)</p>' for rid in empty]
    parts += ["<h2>Recordings</h2>", _overview(recs)]
    parts += ["<h2>Vehicles by class</h2>",
              "<p>Tracks of each class, and the stationary ones among them (vehicles that never move more "
              "than the recipe's <code>smoothing.stationary_radius_m</code>, 1 m by default, from their "
              "median position: parked or standing the whole time).</p>", _counts(recs)]
    parts += ["<h2>Flags and schema checks</h2>",
              "<p>Tracks with each tracksMeta flag; share of tracks rows with each row flag; "
              "the result of <code>dtdata validate</code>.</p>", _flags(recs, reports)]
    parts += ["<h2>Calibration quality</h2>", _calibration(recs)]
    parts += ["<h2>Accuracy against ground truth</h2>",
              "<p>Vehicles, positions, speeds and headings matched frame by frame on the ground "
              f"(2 m gate; errors over tracks of at least {MIN_TRACK_SECONDS:g} s), as "
              "<code>dtdata evaluate kinematics</code> with its defaults; MOTA, IDF1, identity switches, "
              "precision and recall of the boxes in frame pixels (IoU &ge; 0.5, vehicles fully in view).</p>",
              _accuracy(recs)]
    parts.append("<h2>Dataset</h2>")
    parts += [_figure(p, files) for p in figures if p.recording is None]
    for r in recs:
        parts.append(f'<h2 id="rec-{_e(r.recording_id)}">Recording {_e(r.recording_id)}</h2>')
        parts.append(_figure(stills[r.recording_id], files))
        if clips and r.recording_id in clips:
            parts.append(clips[r.recording_id])
        parts += [_figure(p, files) for p in figures if p.recording == r.recording_id]
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"
