"""The standard figures of a trajectory dataset, drawn headless with matplotlib.

Per recording: the speed distribution with its mean, a position heatmap,
a lane-wise mean speed heatmap, the mean speed of all vehicles per frame,
counts per class, a histogram of track lengths, the GCP residuals and the
registration quality over time. Per dataset: box plots of speed per
recording and the per-frame mean speed of several recordings on one axis.

Each function draws from what the recording has. Where the data for a
figure is absent (no lanes, no manifest, no vehicles) it writes no
picture and returns a :class:`Plot` whose ``note`` says what is missing,
so that a report can mark it.

Example:
    >>> plots = plot_build("build/demo", "build/demo/plots")  # doctest: +SKIP
    >>> [p.name for p in plots if p.path]  # doctest: +SKIP
    ['speed', 'positions', ...]
"""

from __future__ import annotations

import logging
import os
import uuid
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from dtdata.errors import OutputError
from dtdata.render.recording import Recording, dataset_recordings

__all__ = ["Plot", "plot_recording", "plot_dataset", "plot_build", "RECORDING_PLOTS", "DATASET_PLOTS"]

log = logging.getLogger(__name__)

_DPI = 100
_SIZE = (6.4, 3.6)


@dataclass(frozen=True)
class Plot:
    """One figure: its file, or why it could not be drawn.

    Attributes:
        name: Short name, e.g. ``speed``.
        title: What the figure shows.
        recording: The recording id, or ``None`` for a dataset figure.
        path: The PNG written, or ``None`` when the data is absent.
        note: Why there is no picture (empty when there is one).
    """

    name: str
    title: str
    recording: str | None
    path: Path | None
    note: str = ""


class _Absent(Exception):
    """The data for a figure is not there; the message says what is missing."""


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, path: Path) -> None:
    tmp = path.with_name(f".{path.stem}.{uuid.uuid4().hex[:8]}.tmp.png")
    try:
        fig.savefig(tmp, dpi=_DPI, bbox_inches="tight")
        os.replace(tmp, path)
    except OSError as exc:
        raise OutputError(f"{path}: cannot write the figure: {exc}") from None
    finally:
        _plt().close(fig)
        if tmp.exists():
            tmp.unlink()


def _tracks(rec: Recording) -> pd.DataFrame:
    if rec.tracks is None:
        raise _Absent("no tracks table")
    if not len(rec.tracks):
        raise _Absent("no vehicles in this recording")
    return rec.tracks


# -- per recording --------------------------------------------------------------


def _speed(rec: Recording, ax: Any) -> None:
    t = _tracks(rec)
    kmh = t["speed"].to_numpy() * 3.6
    ax.hist(kmh, bins=40, color="#4c72b0", alpha=0.85)
    mean = float(np.mean(kmh))
    ax.axvline(mean, color="#c44e52", lw=2, label=f"mean {mean:.1f} km/h")
    ax.set_xlabel("speed (km/h)")
    ax.set_ylabel("rows (vehicle-frames)")
    ax.legend()


def _positions(rec: Recording, ax: Any) -> None:
    t = _tracks(rec)
    x, y = t["xCenter"].to_numpy(), t["yCenter"].to_numpy()
    # Bins of about 1 m along x and 0.5 m across, a lane's resolution.
    bins = (int(np.clip(np.ptp(x), 10, 400)), int(np.clip(np.ptp(y) * 2, 10, 400)))
    h = ax.hist2d(x, y, bins=bins, cmap="viridis", cmin=1)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.figure.colorbar(h[3], ax=ax, label="rows")


def _lane_speed(rec: Recording, ax: Any) -> None:
    t = _tracks(rec)
    if "laneId" not in t or t["laneId"].isna().all():
        raise _Absent("no lane ids (tracks.laneId is null: the build has no lanes)")
    t = t[t["laneId"].notna()]
    along = t["distanceAlong"] if "distanceAlong" in t and t["distanceAlong"].notna().all() else t["xCenter"]
    label = "distance along the road (m)" if along is not t["xCenter"] else "x (m)"
    edges = np.linspace(float(along.min()), float(along.max()) + 1e-9, 31)
    lanes = np.sort(t["laneId"].astype(int).unique())
    grid = np.full((len(lanes), 30), np.nan)
    b = np.clip(np.digitize(along, edges) - 1, 0, 29)
    kmh = t["speed"].to_numpy() * 3.6
    for i, lane in enumerate(lanes):
        sel = t["laneId"].to_numpy() == lane
        for j in range(30):
            m = sel & (b == j)
            if m.any():
                grid[i, j] = kmh[m].mean()
    im = ax.imshow(grid, aspect="auto", origin="lower", cmap="RdYlGn",
                   extent=(edges[0], edges[-1], lanes[0] - 0.5, lanes[-1] + 0.5))
    ax.set_yticks(lanes)
    ax.set_xlabel(label)
    ax.set_ylabel("lane")
    ax.figure.colorbar(im, ax=ax, label="mean speed (km/h)")


def _mean_speed(rec: Recording, ax: Any) -> None:
    t = _tracks(rec)
    g = t.groupby("time")["speed"]
    ax.plot(g.mean().index, g.mean().to_numpy() * 3.6, color="#4c72b0", label="mean speed")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("mean speed (km/h)")
    ax2 = ax.twinx()
    ax2.plot(g.size().index, g.size().to_numpy(), color="#999999", lw=1, label="vehicles")
    ax2.set_ylabel("vehicles in view", color="#777777")


def _classes(rec: Recording, ax: Any) -> None:
    if rec.tracksMeta is None:
        raise _Absent("no tracksMeta table")
    if not len(rec.tracksMeta):
        raise _Absent("no vehicles in this recording")
    counts = rec.tracksMeta["class"].value_counts()
    bars = ax.bar(counts.index.astype(str), counts.to_numpy(), color="#55a868")
    ax.bar_label(bars)
    ax.set_ylabel("vehicles")


def _track_length(rec: Recording, ax: Any) -> None:
    if rec.tracksMeta is None:
        raise _Absent("no tracksMeta table")
    if not len(rec.tracksMeta):
        raise _Absent("no vehicles in this recording")
    fps = rec.fps or 1.0
    seconds = rec.tracksMeta["numFrames"].to_numpy() / fps
    ax.hist(seconds, bins=20, color="#8172b2")
    ax.set_xlabel(f"track length (s); median {np.median(seconds):.1f} s, "
                  f"median path {rec.tracksMeta['traveledDistance'].median():.0f} m")
    ax.set_ylabel("tracks")


def _calibration(rec: Recording, ax: Any) -> None:
    cal = rec.calibration
    res = cal.get("residualsM")
    if not res:
        raise _Absent("no calibration residuals (manifest.json absent or without calibration)")
    cm = np.asarray(res, float) * 100
    bars = ax.bar([str(i + 1) for i in range(len(cm))], cm, color="#dd8452")
    ax.bar_label(bars, fmt="%.2g")
    rmse = float(np.sqrt(np.mean(cm**2)))
    ax.axhline(rmse, color="#c44e52", ls="--", label=f"RMSE {rmse:.2f} cm")
    ax.set_xlabel("GCP")
    ax.set_ylabel("residual on the ground (cm)")
    ax.legend()


def _registration(rec: Recording, ax: Any) -> None:
    reg = rec.registration
    if reg is None or not len(reg):
        raise _Absent("no per-frame registration (frames.parquet absent)")
    fps = rec.fps or 1.0
    t = reg["frame"].to_numpy() / fps
    ok = reg["ok"].to_numpy(bool)
    err = reg["errorPx"].to_numpy(float)
    if not np.isfinite(err).any() or (reg["inliers"] == 0).all():
        ax.text(0.5, 0.5, "stabilisation off: every frame is the reference", ha="center", va="center",
                transform=ax.transAxes)
    ax.plot(t, err, color="#4c72b0", lw=1, label="median reprojection error")
    if (~ok).any():
        ax.scatter(t[~ok], np.zeros((~ok).sum()), color="#c44e52", marker="|", s=200,
                   label=f"degraded frames ({int((~ok).sum())})")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("error (px)")
    ax2 = ax.twinx()
    ax2.plot(t, reg["inliers"].to_numpy(), color="#999999", lw=1)
    ax2.set_ylabel("inlier features", color="#777777")
    ax.legend(loc="upper left")


#: name -> (title, drawing function) of the per-recording figures.
RECORDING_PLOTS: dict[str, tuple[str, Callable[[Recording, Any], None]]] = {
    "speed": ("Speed distribution", _speed),
    "positions": ("Position heatmap", _positions),
    "lane-speed": ("Mean speed by lane", _lane_speed),
    "mean-speed": ("Mean speed per frame", _mean_speed),
    "classes": ("Vehicles per class", _classes),
    "track-length": ("Track lengths", _track_length),
    "calibration": ("GCP residuals", _calibration),
    "registration": ("Registration quality over time", _registration),
}


def plot_recording(rec: Recording, out: Path) -> list[Plot]:
    """Draw every per-recording figure of ``rec`` into ``out/<id>_<name>.png``.

    Returns:
        One :class:`Plot` per figure of :data:`RECORDING_PLOTS`, with
        ``path=None`` and a ``note`` where the data is absent.
    """
    plt = _plt()
    plots = []
    for name, (title, draw) in RECORDING_PLOTS.items():
        fig, ax = plt.subplots(figsize=_SIZE)
        try:
            draw(rec, ax)
        except _Absent as exc:
            plt.close(fig)
            plots.append(Plot(name, title, rec.recording_id, None, str(exc)))
            continue
        ax.set_title(f"{rec.recording_id}: {title}")
        path = out / f"{rec.recording_id}_{name}.png"
        _save(fig, path)
        plots.append(Plot(name, title, rec.recording_id, path))
    return plots


# -- per dataset ----------------------------------------------------------------


def _with_tracks(recs: list[Recording]) -> list[Recording]:
    return [r for r in recs if r.tracks is not None and len(r.tracks)]


def _speed_boxes(recs: list[Recording], ax: Any) -> None:
    have = _with_tracks(recs)
    if not have:
        raise _Absent("no recording has vehicles")
    ax.boxplot([r.tracks["speed"].to_numpy() * 3.6 for r in have], showfliers=False)  # type: ignore[index]
    ax.set_xticks(range(1, len(have) + 1), [r.recording_id for r in have], rotation=30 if len(have) > 6 else 0)
    ax.set_ylabel("speed (km/h)")


def _mean_speeds(recs: list[Recording], ax: Any) -> None:
    have = _with_tracks(recs)
    if not have:
        raise _Absent("no recording has vehicles")
    for r in have[:12]:
        g = r.tracks.groupby("time")["speed"].mean()  # type: ignore[union-attr]
        ax.plot(g.index, g.to_numpy() * 3.6, lw=1.2, label=r.recording_id)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("mean speed (km/h)")
    ax.legend(fontsize="small", ncol=2)


#: name -> (title, drawing function) of the per-dataset figures.
DATASET_PLOTS: dict[str, tuple[str, Callable[[list[Recording], Any], None]]] = {
    "speed-by-recording": ("Speed per recording", _speed_boxes),
    "mean-speed-by-recording": ("Mean speed per frame, by recording (first 12)", _mean_speeds),
}


def plot_dataset(recs: list[Recording], out: Path, name: str = "dataset") -> list[Plot]:
    """Draw the per-dataset figures into ``out/<name>_<figure>.png``."""
    plt = _plt()
    plots = []
    for fig_name, (title, draw) in DATASET_PLOTS.items():
        fig, ax = plt.subplots(figsize=_SIZE)
        try:
            draw(recs, ax)
        except _Absent as exc:
            plt.close(fig)
            plots.append(Plot(fig_name, title, None, None, str(exc)))
            continue
        ax.set_title(title)
        path = out / f"{name}_{fig_name}.png"
        _save(fig, path)
        plots.append(Plot(fig_name, title, None, path))
    return plots


def plot_build(
    build: str | Path,
    out: str | Path | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> list[Plot]:
    """Every figure of a build: per recording, then per dataset.

    Args:
        build: A build folder (the output of ``dtdata build``).
        out: Folder for the PNGs; default ``BUILD/plots``. Created if missing.
        progress: Optional callback ``(recordings done, recordings total)``.

    Returns:
        The figures, drawn or marked absent.

    Raises:
        InputError: ``build`` holds no recording.
        OutputError: ``out`` cannot be written.

    Example:
        >>> plot_build("build/demo")  # doctest: +SKIP
    """
    recs = dataset_recordings(build)
    return plot_recordings(recs, Path(out) if out is not None else Path(build) / "plots", progress)


def plot_recordings(
    recs: list[Recording], out: Path, progress: Callable[[int, int], None] | None = None
) -> list[Plot]:
    """Every figure of already opened recordings into ``out``."""
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"{out}: cannot create the folder for the figures: {exc.strerror}") from None
    plots: list[Plot] = []
    for i, rec in enumerate(recs):
        plots.extend(plot_recording(rec, out))
        if progress is not None:
            progress(i + 1, len(recs))
    plots.extend(plot_dataset(recs, out))
    return plots
