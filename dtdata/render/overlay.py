"""What to draw on each frame of a recording, computed from its tables.

:class:`Overlay` turns the tracks table into per-frame drawing data once,
up front: each row's oriented box (the vehicle's footprint on the ground,
from ``xCenter``, ``yCenter``, ``heading`` and tracksMeta's ``length`` and
``width``) and ground anchor in reference pixels, its label, and its class
colour. :meth:`Overlay.frame` then maps one frame's shapes from reference
pixels into that frame's own pixels with the inverse of the frame's
registration homography (identity when the build recorded none), so boxes
stay on the vehicles while the drone drifts.

In a top-down view a vehicle's roof is seen farther from the nadir than its
footprint; the build moves box centres towards the nadir to land on the
footprint (:func:`dtdata.geometry.calibrate.parallax_scale`). The overlay undoes
that move so the drawn box sits on the vehicle as it is seen.

Example:
    >>> ov = Overlay.from_recording(open_recording("build/demo/demo01"))  # doctest: +SKIP
    >>> shapes = ov.frame(10)  # doctest: +SKIP
    >>> shapes.boxes.shape  # (vehicles, 4 corners, xy) in frame pixels  # doctest: +SKIP
    (12, 4, 2)
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import cv2
import numpy as np
import pandas as pd

from dtdata.geometry.calibrate import parallax_scale
from dtdata.render.recording import Recording, registration_homographies
from dtdata.vehicles import CLASS_HEIGHT_M

__all__ = ["Overlay", "FrameShapes", "CLASS_COLORS", "LAYERS", "lane_centre_lines"]

log = logging.getLogger(__name__)

#: Layers that the renderer can draw, in drawing order.
LAYERS = ("lanes", "gcps", "trails", "boxes", "bbox", "ids", "speed")

#: Class -> BGR colour.
CLASS_COLORS: dict[str, tuple[int, int, int]] = {
    "car": (60, 200, 60),
    "van": (0, 200, 255),
    "truck": (60, 60, 240),
    "bus": (200, 80, 200),
    "motorcycle": (255, 180, 0),
    "bicycle": (255, 255, 0),
    "person": (180, 180, 255),
    "unknown": (200, 200, 200),
}

# Used where tracksMeta lacks a size: a typical car, metres.
_DEFAULT_LENGTH_M = 4.5
_DEFAULT_WIDTH_M = 1.8


@dataclass(frozen=True)
class FrameShapes:
    """The shapes of one frame, in that frame's own pixels (before output scaling).

    Attributes:
        track_ids: (N,) track ids of the vehicles in the frame.
        classes: (N,) class names.
        speeds_kmh: (N,) current speed in km/h.
        boxes: (N, 4, 2) oriented box corners.
        bboxes: (N, 4) axis-aligned boxes ``x1, y1, x2, y2`` from the table (NaN where none).
        trails: N arrays (K, 2) of past anchor positions, oldest first.
        lanes: Lane centre lines, arrays (K, 2).
        gcps: (G, 2) GCP positions.
        gcp_labels: G labels (residual in cm).
    """

    track_ids: np.ndarray
    classes: np.ndarray
    speeds_kmh: np.ndarray
    boxes: np.ndarray
    bboxes: np.ndarray
    trails: list[np.ndarray]
    lanes: list[np.ndarray]
    gcps: np.ndarray
    gcp_labels: list[str]


def _apply(H: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Apply a homography to (..., 2) points."""
    shape = pts.shape
    if pts.size == 0:
        return pts.astype(np.float64)
    out = cv2.perspectiveTransform(pts.reshape(-1, 1, 2).astype(np.float64), H)
    return out.reshape(shape)


def lane_centre_lines(tracks: pd.DataFrame, bins: int = 24) -> dict[int, np.ndarray]:
    """Lane centre lines in ground metres, estimated from the rows' ``laneId``.

    The rows of each lane are projected on the road's main direction (the
    principal axis of all positions), cut into ``bins`` equal slices, and the
    median position of each slice with enough rows becomes a vertex.

    Returns:
        laneId -> (K, 2) polyline in metres; empty when no row has a lane.
    """
    if "laneId" not in tracks.columns or tracks["laneId"].isna().all():
        return {}
    xy = tracks[["xCenter", "yCenter"]].to_numpy(dtype=np.float64)
    centre = xy.mean(axis=0)
    _, _, vt = np.linalg.svd(xy - centre, full_matrices=False)
    axis = vt[0]
    s = (xy - centre) @ axis
    edges = np.linspace(s.min(), s.max(), bins + 1)
    lanes: dict[int, np.ndarray] = {}
    lane = tracks["laneId"].to_numpy()
    for lid in pd.unique(tracks["laneId"].dropna()):
        sel = lane == lid
        idx = np.clip(np.digitize(s[sel], edges) - 1, 0, bins - 1)
        pts = [np.median(xy[sel][idx == b], axis=0) for b in range(bins) if (idx == b).sum() >= 3]
        if len(pts) >= 2:
            lanes[int(lid)] = np.array(pts)
    return lanes


class Overlay:
    """Per-frame shapes of one recording, computed once from its tables.

    Args:
        tracks: The tracks table.
        meta: The tracksMeta table (class, length, width), or ``None``.
        ground_to_ref: 3x3 homography ground metres -> reference pixels.
        frame_to_ref: (F, 3, 3) per-frame homographies frame -> reference.
        view: ``"top-down"`` or ``"oblique"``.
        altitude_m: Flight altitude, for the top-down parallax.
        frame_size: (width, height) of the video, for the nadir.
        gcps: Recorded GCPs (``pixel``, ``residualM``), reference pixels.
        trail_frames: Length of the trails in frames.
        lanes: laneId -> (K, 2) centre line in ground metres (the lanes the
            build used, from manifest.json); estimated from laneId when empty.
    """

    def __init__(
        self,
        tracks: pd.DataFrame,
        meta: pd.DataFrame | None,
        ground_to_ref: np.ndarray | None,
        frame_to_ref: np.ndarray,
        view: str = "top-down",
        altitude_m: float | None = None,
        frame_size: tuple[int, int] = (0, 0),
        gcps: list[dict] | None = None,
        trail_frames: int = 45,
        lanes: dict[int, np.ndarray] | None = None,
    ) -> None:
        t = tracks.sort_values(["trackId", "frame"], kind="stable").reset_index(drop=True)
        n = len(t)
        self.frame_to_ref = frame_to_ref
        self.ref_to_frame = np.linalg.inv(frame_to_ref)
        self.trail_frames = int(trail_frames)
        self._frame = t["frame"].to_numpy(np.int64)
        self._tid = t["trackId"].to_numpy(np.int64)
        self._speed_kmh = t["speed"].to_numpy(np.float64) * 3.6
        cls = pd.Series("unknown", index=t.index, dtype=object)
        length = np.full(n, _DEFAULT_LENGTH_M)
        width = np.full(n, _DEFAULT_WIDTH_M)
        if meta is not None and len(meta):
            m = meta.set_index("trackId")
            cls = t["trackId"].map(m["class"]).fillna("unknown")
            if "length" in m:
                length = t["trackId"].map(m["length"]).astype(float).fillna(_DEFAULT_LENGTH_M).to_numpy()
            if "width" in m:
                width = t["trackId"].map(m["width"]).astype(float).fillna(_DEFAULT_WIDTH_M).to_numpy()
        self._class = cls.to_numpy(dtype=object)
        # Anchors in reference pixels come straight from the table.
        self._anchor = t[["uRef", "vRef"]].to_numpy(np.float64)
        # Oriented footprint corners on the ground, then in reference pixels.
        if ground_to_ref is not None:
            h = np.radians(t["heading"].to_numpy(np.float64))
            d = np.stack([np.cos(h), np.sin(h)], 1)
            nrm = np.stack([-np.sin(h), np.cos(h)], 1)
            c = t[["xCenter", "yCenter"]].to_numpy(np.float64)
            half_l, half_w = (length / 2)[:, None], (width / 2)[:, None]
            corners = np.stack(
                [c + d * half_l + nrm * half_w, c - d * half_l + nrm * half_w,
                 c - d * half_l - nrm * half_w, c + d * half_l - nrm * half_w],
                axis=1,
            )
            self._box_ref = _apply(ground_to_ref, corners)
            if view == "top-down" and altitude_m and frame_size[0] > 0:
                nadir = np.array([(frame_size[0] - 1) / 2.0, (frame_size[1] - 1) / 2.0])
                k = np.array([parallax_scale(CLASS_HEIGHT_M.get(str(x), 1.5), altitude_m) for x in self._class])
                # Same scale as the build, inverted: footprint -> box centre as seen.
                centre = self._box_ref.mean(axis=1, keepdims=True)
                shift = (centre - nadir) / k[:, None, None] - (centre - nadir)
                self._box_ref = self._box_ref + shift
        else:
            self._box_ref = None
        bb = ["bboxLeft", "bboxTop", "bboxWidth", "bboxHeight"]
        if all(col in t for col in bb):
            b = t[bb].to_numpy(np.float64)
            self._bbox = np.stack([b[:, 0], b[:, 1], b[:, 0] + b[:, 2], b[:, 1] + b[:, 3]], 1)
        else:
            self._bbox = np.full((n, 4), np.nan)
        # Row ranges per frame (rows sorted by frame) and per track.
        self._by_frame = np.argsort(self._frame, kind="stable")
        self._frame_sorted = self._frame[self._by_frame]
        starts = np.r_[0, np.flatnonzero(np.diff(self._tid)) + 1] if n else np.zeros(0, np.int64)
        self._track_start = np.repeat(starts, np.diff(np.r_[starts, n])) if n else np.zeros(0, np.int64)
        # The lane geometry the build used (manifest.json), else estimated from laneId.
        lane_lines = lanes if lanes else lane_centre_lines(t)
        self._lanes_ref = {
            lid: _apply(ground_to_ref, line) for lid, line in lane_lines.items()
        } if ground_to_ref is not None else {}
        gcps = gcps or []
        self._gcp_ref = np.array([g["pixel"] for g in gcps], np.float64).reshape(-1, 2)
        self._gcp_labels = [
            f"{100 * g['residualM']:.1f} cm" if g.get("residualM") is not None else "" for g in gcps
        ]

    @classmethod
    def from_recording(cls, rec: Recording, trail_seconds: float = 1.5) -> Overlay:
        """Build the overlay of a recording (it needs the tracks table).

        Raises:
            InputError: The recording has no readable tracks table.
        """
        rec.require("tracks")
        assert rec.tracks is not None
        rm = rec.recordingMeta.iloc[0] if rec.recordingMeta is not None and len(rec.recordingMeta) else None
        num_frames = rec.num_frames or (int(rec.tracks["frame"].max()) + 1 if len(rec.tracks) else 1)
        if rec.registration is None:
            log.warning("%s: no per-frame registration recorded; drawing without motion compensation", rec.folder)
        ground_to_ref = rec.ground_to_reference
        if ground_to_ref is None:
            log.warning("%s: no calibration in manifest.json; oriented boxes and lanes are not drawn", rec.folder)
        size = (int(rm["frameWidth"]), int(rm["frameHeight"])) if rm is not None else (0, 0)
        return cls(
            rec.tracks,
            rec.tracksMeta,
            ground_to_ref,
            registration_homographies(rec, num_frames),
            view=str(rm["view"]) if rm is not None else "top-down",
            altitude_m=float(rm["altitude"]) if rm is not None else None,
            frame_size=size,
            gcps=rec.gcps,
            trail_frames=int(round(trail_seconds * (rec.fps or 30.0))),
            lanes={
                int(ln["id"]): np.asarray(ln["centerline"], np.float64)
                for ln in ((rec.manifest or {}).get("lanes") or {}).get("lanes") or []
            },
        )

    @property
    def num_lanes(self) -> int:
        """How many lane centre lines the overlay draws."""
        return len(self._lanes_ref)

    def frame(self, frame: int) -> FrameShapes:
        """The shapes of recording frame ``frame`` in that frame's own pixels."""
        lo, hi = np.searchsorted(self._frame_sorted, [frame, frame + 1])
        rows = self._by_frame[lo:hi]
        H = self.ref_to_frame[frame] if 0 <= frame < len(self.ref_to_frame) else np.eye(3)
        boxes = (
            _apply(H, self._box_ref[rows]) if self._box_ref is not None else np.zeros((0, 4, 2))
        )
        # Every trail and lane line through the homography at once, then cut apart.
        firsts = np.maximum(self._track_start[rows], rows - self.trail_frames).astype(np.int64)
        pieces = [self._anchor[a : r + 1] for a, r in zip(firsts.tolist(), rows.tolist(), strict=True)]
        pieces += list(self._lanes_ref.values())
        ends = np.cumsum([len(p) for p in pieces]).tolist()
        mapped = _apply(H, np.concatenate(pieces).reshape(-1, 2)) if pieces else np.zeros((0, 2))
        lines = [mapped[i:j] for i, j in zip([0, *ends[:-1]], ends, strict=True)]
        return FrameShapes(
            track_ids=self._tid[rows],
            classes=self._class[rows],
            speeds_kmh=self._speed_kmh[rows],
            boxes=boxes,
            bboxes=self._bbox[rows],
            trails=lines[: len(rows)],
            lanes=lines[len(rows) :],
            gcps=_apply(H, self._gcp_ref),
            gcp_labels=self._gcp_labels,
        )
