"""Lane maps as files: the ``lanes.geojson`` of every recording.

``lanes.geojson`` is a GeoJSON FeatureCollection with one Feature per lane:

- ``geometry``: a LineString, the lane's centre line in its driving
  direction. Coordinates are ``[longitude, latitude]`` (WGS84, as RFC 7946
  asks) when the flight's GCPs were given in latitude/longitude, else
  ``[x, y]`` in the recording's ground metres (the frame of ``xCenter``,
  ``yCenter``);
- ``properties``: ``laneId`` (as in the tracks table), ``width`` (m),
  ``reach`` (m a row may lie past the centre line's ends and still be in the
  lane; null for no end), ``lengthM`` (arc length), and ``x``/``y``: the
  centre line in ground metres whatever the coordinates above are.

Top-level members: ``dtdataCoordinates`` (``"wgs84"`` or ``"local-metres"``),
``source`` (``declared`` or ``inferred``) and ``warnings`` (as in
``manifest.json``'s ``lanes``).

Example:
    >>> import numpy as np, tempfile, pathlib
    >>> from dtdata.dataset.lanes import Lane, LaneMap
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "lanes.geojson"
    >>> _ = write_lanes_geojson(LaneMap([Lane(1, np.array([[0.0, 0.0], [50.0, 0.0]]), 3.5)], "declared"), p)
    >>> read_lanes_geojson(p).lanes[0].width
    3.5
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from dtdata.dataset.lanes import Lane, LaneMap
from dtdata.errors import InputError

__all__ = ["lanes_geojson", "read_lanes_geojson", "write_lanes_geojson"]


def lanes_geojson(lane_map: LaneMap, geo: Any = None) -> dict[str, Any]:
    """The GeoJSON of a lane map; ``geo`` (a ``GeoFrame``) gives WGS84 coordinates."""
    features = []
    for ln in lane_map.lanes:
        xy = np.round(ln.centerline, 3)
        if geo is not None:
            lat, lon = geo.to_geo(ln.centerline)
            coords = np.round(np.c_[lon, lat], 9).tolist()
        else:
            coords = xy.tolist()
        features.append(
            {
                "type": "Feature",
                "geometry": {"type": "LineString", "coordinates": coords},
                "properties": {
                    "laneId": ln.id,
                    "width": round(float(ln.width), 3),
                    "reach": None if math.isinf(ln.reach) else ln.reach,
                    "lengthM": round(ln.length, 3),
                    "x": xy[:, 0].tolist(),
                    "y": xy[:, 1].tolist(),
                },
            }
        )
    return {
        "type": "FeatureCollection",
        "dtdataCoordinates": "wgs84" if geo is not None else "local-metres",
        "source": lane_map.source,
        "warnings": list(lane_map.warnings),
        "features": features,
    }


def write_lanes_geojson(lane_map: LaneMap, path: Path, geo: Any = None) -> Path:
    """Write :func:`lanes_geojson` to ``path`` (the caller writes into a staging folder)."""
    path = Path(path)
    path.write_text(json.dumps(lanes_geojson(lane_map, geo), indent=1) + "\n", encoding="utf-8")
    return path


def read_lanes_geojson(path: str | Path) -> LaneMap:
    """A lane map from a ``lanes.geojson`` that dtdata wrote (ground metres from ``x``/``y``).

    Raises:
        InputError: The file is missing, not JSON, or a feature lacks a
            field; the message names the file and the feature.
    """
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(f"{path}: lane map not found") from None
    except (OSError, ValueError) as exc:
        raise InputError(f"{path}: not a readable GeoJSON file ({exc})") from None
    if not isinstance(data, dict) or data.get("type") != "FeatureCollection":
        raise InputError(f"{path}: expected a GeoJSON FeatureCollection of lanes")
    lanes = []
    for i, f in enumerate(data.get("features") or []):
        props = (f or {}).get("properties") or {}
        try:
            xy = np.c_[np.asarray(props["x"], dtype=np.float64), np.asarray(props["y"], dtype=np.float64)]
            reach = props.get("reach")
            lanes.append(Lane(int(props["laneId"]), xy, float(props["width"]), math.inf if reach is None else float(reach)))
        except (KeyError, TypeError, ValueError) as exc:
            raise InputError(
                f"{path}: features[{i}]: expected properties laneId, width, x and y of a lane ({exc})"
            ) from None
    try:
        return LaneMap(lanes, str(data.get("source") or "declared"), list(data.get("warnings") or []))
    except ValueError as exc:
        raise InputError(f"{path}: {exc}") from None
