"""Ground truth of a synthetic flight: ``truth.parquet`` and MOTChallenge ``gt.txt``.

``truth.parquet`` has one row per frame and vehicle whose box is at least
partly in the image, sorted by frame then ``trackId``:

========================  =========  ==================================================
column                    type       meaning
========================  =========  ==================================================
frame                     int32      0-based frame number
time                      float64    frame / fps, s
trackId                   int32      1, 2, ... in order of first appearance
class                     string     car, van, truck, bus or motorcycle
xCenter, yCenter          float64    footprint centre on the road (z = 0), m
heading                   float64    atan2(yVelocity, xVelocity), degrees in (-180, 180]
                                     (standing: the direction of its lane)
length, width, height     float64    box size, m
xVelocity, yVelocity      float64    m/s, exact from the simulation
speed                     float64    norm of the velocity, m/s
xAcceleration, ...        float64    m/s², the acceleration applied from this instant
laneIndex                 int32      lane containing the centre (1 to 2N, increasing y;
                                     on a curved road increasing n, to the left)
bboxLeft, bboxTop,        float64    axis-aligned box of the 8 projected corners in this
bboxWidth, bboxHeight                frame's pixels, clipped to [0, w-1] x [0, h-1]
visibility                float64    clipped box area / unclipped box area
uRef, vRef                float64    footprint centre projected with the frame-0 camera
========================  =========  ==================================================

The Parquet schema metadata holds the spec (``dtdata.synth.spec``), the
reference camera (``dtdata.synth.camera``), the MOT class ids
(``dtdata.synth.mot_classes``) and the road (``dtdata.synth.road``: lane
count and widths; on a curved road also ``"shape": "curved"`` and
``radius_m``) as JSON. Every column is in world coordinates; on a curved
road only ``laneIndex`` comes from the road coordinates of
:mod:`dtdata.synth.shape`, whose :func:`~dtdata.synth.shape.true_lanes`
gives the lanes as world polylines.

``gt.txt`` lines are ``frame+1,trackId,bb_left,bb_top,bb_width,bb_height,1,cls,visibility``
with the numeric classes of :data:`~dtdata.synth.vehicles.MOT_CLASS_IDS`.
"""

from __future__ import annotations

from pathlib import Path
from types import TracebackType

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from dtdata.synth.camera import Camera
from dtdata.synth.drawing import VehicleBoxes
from dtdata.synth.road import RoadLayout
from dtdata.synth.traffic import TrafficState
from dtdata.synth.vehicles import CLASSES, MOT_CLASS_IDS

_F64 = pa.float64()
TRUTH_SCHEMA = pa.schema(
    [
        ("frame", pa.int32()),
        ("time", _F64),
        ("trackId", pa.int32()),
        ("class", pa.string()),
        ("xCenter", _F64),
        ("yCenter", _F64),
        ("heading", _F64),
        ("length", _F64),
        ("width", _F64),
        ("height", _F64),
        ("xVelocity", _F64),
        ("yVelocity", _F64),
        ("speed", _F64),
        ("xAcceleration", _F64),
        ("yAcceleration", _F64),
        ("laneIndex", pa.int32()),
        ("bboxLeft", _F64),
        ("bboxTop", _F64),
        ("bboxWidth", _F64),
        ("bboxHeight", _F64),
        ("visibility", _F64),
        ("uRef", _F64),
        ("vRef", _F64),
    ]
)
_CLASS_NAMES = np.array(CLASSES, dtype=object)
_MOT_IDS = np.array([MOT_CLASS_IDS[c] for c in CLASSES])


class TruthWriter:
    """Streams truth rows to Parquet (a row group every ``flush_frames`` frames) and gt.txt.

    Args:
        truth_path: Parquet file to write.
        gt_path: MOTChallenge text file to write.
        metadata: Schema metadata (string keys and values).
        flush_frames: Frames per Parquet row group.
    """

    def __init__(
        self,
        truth_path: str | Path,
        gt_path: str | Path,
        metadata: dict[str, str],
        flush_frames: int = 256,
    ):
        self.schema = TRUTH_SCHEMA.with_metadata(metadata)
        self._parquet = pq.ParquetWriter(str(truth_path), self.schema)
        self._gt = open(gt_path, "w", encoding="ascii", newline="\n")
        self._flush_frames = flush_frames
        self._chunks: list[dict[str, np.ndarray]] = []
        self._frames_buffered = 0
        self._track_ids: dict[int, int] = {}
        self.rows = 0

    @property
    def num_tracks(self) -> int:
        """Vehicles seen so far."""
        return len(self._track_ids)

    def add(
        self,
        frame: int,
        time: float,
        state: TrafficState,
        boxes: VehicleBoxes,
        reference: Camera,
        road: RoadLayout,
        lateral: np.ndarray | None = None,
    ) -> int:
        """Add the rows of one frame; returns how many.

        ``state`` is in world coordinates; ``lateral`` is each vehicle's
        offset n across a curved road, which gives its ``laneIndex``
        (default: ``state.y``, the straight road's).
        """
        idx = np.flatnonzero(boxes.visible)
        idx = idx[np.argsort(state.uid[idx], kind="stable")]
        for uid in state.uid[idx]:
            self._track_ids.setdefault(int(uid), len(self._track_ids) + 1)
        n = idx.size
        x, y = state.x[idx], state.y[idx]
        vx, vy = state.vx[idx], state.vy[idx]
        heading = np.degrees(state.heading[idx])
        heading = np.where(heading <= -180.0, heading + 360.0, heading)
        ref = reference.project(np.c_[x, y, np.zeros(n)]) if n else np.zeros((0, 2))
        clip = boxes.clipped[idx]
        cols = {
            "frame": np.full(n, frame, np.int32),
            "time": np.full(n, time, np.float64),
            "trackId": np.array([self._track_ids[int(u)] for u in state.uid[idx]], np.int32),
            "class": _CLASS_NAMES[state.cls[idx]],
            "xCenter": x,
            "yCenter": y,
            "heading": heading,
            "length": state.length[idx],
            "width": state.width[idx],
            "height": state.height[idx],
            "xVelocity": vx,
            "yVelocity": vy,
            "speed": np.hypot(vx, vy),
            "xAcceleration": state.ax[idx],
            "yAcceleration": state.ay[idx],
            "laneIndex": np.asarray(
                road.lane_index(y if lateral is None else lateral[idx]), np.int32
            ).reshape(n),
            "bboxLeft": clip[:, 0],
            "bboxTop": clip[:, 1],
            "bboxWidth": clip[:, 2] - clip[:, 0],
            "bboxHeight": clip[:, 3] - clip[:, 1],
            "visibility": boxes.visibility[idx],
            "uRef": ref[:, 0],
            "vRef": ref[:, 1],
        }
        mot = _MOT_IDS[state.cls[idx]]
        lines = [
            f"{frame + 1},{t},{bl:.3f},{bt:.3f},{bw:.3f},{bh:.3f},1,{c},{v:.4f}\n"
            for t, bl, bt, bw, bh, c, v in zip(
                cols["trackId"],
                cols["bboxLeft"],
                cols["bboxTop"],
                cols["bboxWidth"],
                cols["bboxHeight"],
                mot,
                cols["visibility"],
                strict=True,
            )
        ]
        self._gt.writelines(lines)
        self._chunks.append(cols)
        self._frames_buffered += 1
        self.rows += n
        if self._frames_buffered >= self._flush_frames:
            self._flush()
        return n

    def _flush(self) -> None:
        if not self._chunks:
            return
        data = {name: np.concatenate([c[name] for c in self._chunks]) for name in self.schema.names}
        arrays = [pa.array(data[f.name], type=f.type) for f in self.schema]
        self._parquet.write_table(pa.Table.from_arrays(arrays, schema=self.schema))
        self._chunks = []
        self._frames_buffered = 0

    def close(self) -> None:
        """Write what is buffered and close both files."""
        try:
            self._flush()
        finally:
            self._parquet.close()
            self._gt.close()

    def __enter__(self) -> TruthWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
