"""Ground control points given as latitude/longitude or as measured distances.

Two ways of taking GCPs besides local metres:

* **Latitude and longitude** (WGS84 degrees, e.g. read off a map). They are
  projected with pyproj onto a transverse Mercator plane centred on the
  GCPs' mean position, so the ground frame is metric with x east, y north
  and z up (right-handed), and the scale error stays below 1e-6 over a few
  kilometres. :class:`GeoFrame` keeps the projection so tables can carry
  latitude and longitude again.
* **Pixels and the distances between them** (a map's "measure distance"
  tool, a tape). Four or more points with at least ``2 N - 3`` distances fix
  their layout up to a rigid motion; the frame is chosen with the first
  point at the origin and the second on the +x axis, turned so that it is
  right-handed seen from above (as the image is).

Example:
    >>> g = GeoFrame.around([48.0, 48.001], [11.0, 11.001])
    >>> xy = g.to_local([48.0005], [11.0005])
    >>> bool(abs(xy).max() < 1e-6)
    True
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from dtdata.errors import CalibrationError

__all__ = ["GeoFrame", "layout_from_distances", "mirrored"]


@dataclass(frozen=True)
class GeoFrame:
    """A local metric frame (x east, y north, metres) around a WGS84 origin.

    Attributes:
        lat0, lon0: Origin in degrees.
    """

    lat0: float
    lon0: float

    @classmethod
    def around(cls, lat: Sequence[float], lon: Sequence[float]) -> GeoFrame:
        """A frame centred on the mean of the given positions (degrees)."""
        return cls(float(np.mean(lat)), float(np.mean(lon)))

    @property
    def proj(self) -> str:
        """The PROJ string of the local frame."""
        return (
            f"+proj=tmerc +lat_0={self.lat0:.9f} +lon_0={self.lon0:.9f} +k=1 +x_0=0 +y_0=0 "
            "+ellps=WGS84 +units=m +no_defs"
        )

    def _transformer(self, inverse: bool = False):  # noqa: ANN202 - pyproj type
        from pyproj import Transformer

        if inverse:
            return Transformer.from_crs(self.proj, "EPSG:4326", always_xy=True)
        return Transformer.from_crs("EPSG:4326", self.proj, always_xy=True)

    def to_local(self, lat: Sequence[float], lon: Sequence[float]) -> np.ndarray:
        """(N, 2) local metres (x east, y north) of positions in degrees."""
        x, y = self._transformer().transform(np.asarray(lon, float), np.asarray(lat, float))
        return np.c_[np.atleast_1d(x), np.atleast_1d(y)]

    def to_geo(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(latitude, longitude) in degrees of local points (N, 2)."""
        p = np.asarray(xy, float).reshape(-1, 2)
        lon, lat = self._transformer(inverse=True).transform(p[:, 0], p[:, 1])
        return np.atleast_1d(lat), np.atleast_1d(lon)


def mirrored(pixels: np.ndarray, world: np.ndarray) -> bool:
    """True when the ground points are a mirror image of the pixels.

    Image pixels (x right, y down) seen from above map onto a right-handed
    ground frame (z up) with a reflection, so the signed area of any three
    well-spread points flips sign between pixels and ground. When it does not,
    the ground coordinates are mirrored: latitude and longitude swapped, or
    a y axis that points the wrong way.
    """
    px = np.asarray(pixels, float).reshape(-1, 2)
    wd = np.asarray(world, float).reshape(-1, 2)
    a = px - px.mean(0)
    b = wd - wd.mean(0)
    # Best linear map px -> world by least squares; its determinant's sign is
    # the orientation of the whole set.
    m, *_ = np.linalg.lstsq(a, b, rcond=None)
    return bool(np.linalg.det(m) > 0)


def layout_from_distances(
    ids: Sequence[str], pixels: np.ndarray, distances: Sequence[tuple[str, str, float]], where: str
) -> tuple[np.ndarray, np.ndarray]:
    """Ground positions of points from measured distances between them.

    Args:
        ids: Point ids, in order.
        pixels: (N, 2) their reference pixels (to pick the orientation).
        distances: ``(id a, id b, metres)``.
        where: Recipe location for messages, e.g. ``site.yaml: flights[0]``.

    Returns:
        (N, 2) positions in metres (first point at the origin, second on +x)
        and the residual of each distance in metres (fitted minus measured).

    Raises:
        CalibrationError: Unknown ids, too few distances, or a point that
            the distances do not fix.

    Example:
        >>> import numpy as np
        >>> px = np.array([[0, 0], [100, 0], [100, 50], [0, 50.0]])
        >>> d = [("a", "b", 10), ("b", "c", 5), ("c", "d", 10), ("d", "a", 5), ("a", "c", 125 ** 0.5)]
        >>> xy, res = layout_from_distances("abcd", px, d, "r")
        >>> np.round(xy, 6).tolist()
        [[0.0, 0.0], [10.0, 0.0], [10.0, -5.0], [0.0, -5.0]]
    """
    from scipy.optimize import least_squares

    index = {str(k): i for i, k in enumerate(ids)}
    n = len(index)
    pairs = []
    for k, (a, b, m) in enumerate(distances):
        for name in (a, b):
            if str(name) not in index:
                raise CalibrationError(
                    f"{where}.gcp_distances[{k}]: unknown GCP id {name!r}; expected one of "
                    + ", ".join(repr(i) for i in index)
                )
        if str(a) == str(b):
            raise CalibrationError(f"{where}.gcp_distances[{k}]: a distance needs two different GCPs")
        pairs.append((index[str(a)], index[str(b)], float(m)))
    if len(pairs) < 2 * n - 3:
        raise CalibrationError(
            f"{where}.gcp_distances: {len(pairs)} distances cannot fix {n} points; "
            f"expected at least {2 * n - 3} (all 6 for four points give a check)"
        )
    known: dict[int, list[tuple[int, float]]] = {i: [] for i in range(n)}
    for i, j, m in pairs:
        known[i].append((j, m))
        known[j].append((i, m))
    # Start: place points one by one by trilateration from two placed ones.
    pos = np.full((n, 2), np.nan)
    pos[0] = 0.0
    d01 = next((m for j, m in known[0] if j == 1), None)
    if d01 is None:
        raise CalibrationError(
            f"{where}.gcp_distances: expected the distance between the first two GCPs "
            f"({ids[0]!r} and {ids[1]!r}), which sets the x axis"
        )
    pos[1] = (d01, 0.0)
    px = np.asarray(pixels, float)
    for _ in range(n):
        for i in range(n):
            if np.isfinite(pos[i, 0]):
                continue
            refs = [(j, m) for j, m in known[i] if np.isfinite(pos[j, 0])]
            if len(refs) < 2:
                continue
            (j, rj), (k, rk) = refs[0], refs[1]
            pos[i] = _trilaterate(pos[j], rj, pos[k], rk, px[[j, k, i]])
    missing = [ids[i] for i in range(n) if not np.isfinite(pos[i, 0])]
    if missing:
        raise CalibrationError(
            f"{where}.gcp_distances: GCP {missing[0]!r} is not fixed by the distances; "
            "expected distances to at least two other GCPs"
        )

    def resid(v: np.ndarray) -> np.ndarray:
        p = np.r_[0.0, 0.0, v[0], 0.0, v[1:]].reshape(n, 2)
        return np.array([np.linalg.norm(p[i] - p[j]) - m for i, j, m in pairs])

    x0 = np.r_[pos[1, 0], pos[2:].ravel()]
    fit = least_squares(resid, x0)
    out = np.r_[0.0, 0.0, fit.x[0], 0.0, fit.x[1:]].reshape(n, 2)
    if mirrored(px, out):
        out[:, 1] *= -1
    return out, resid(np.r_[out[1, 0], out[2:].ravel()])


def _trilaterate(a: np.ndarray, ra: float, b: np.ndarray, rb: float, px: np.ndarray) -> np.ndarray:
    """The point at distance ra from a and rb from b, on the side the pixels show."""
    d = float(np.linalg.norm(b - a))
    if d == 0:
        return np.array([np.nan, np.nan])
    x = (ra**2 - rb**2 + d**2) / (2 * d)
    y = np.sqrt(max(ra**2 - x**2, 0.0))
    ex = (b - a) / d
    ey = np.array([-ex[1], ex[0]])
    cands = [a + x * ex + y * ey, a + x * ex - y * ey]
    # Pick the candidate whose triangle (a, b, p) has the orientation opposite
    # to the pixel triangle (pixels are a mirror of the right-handed ground).
    pa, pb, pp = px
    s_px = np.sign(_cross(pb - pa, pp - pa))
    for c in cands:
        if np.sign(_cross(b - a, c - a)) == -s_px:
            return c
    return cands[0]


def _cross(a: np.ndarray, b: np.ndarray) -> float:
    return float(a[0] * b[1] - a[1] * b[0])
