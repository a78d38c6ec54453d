"""Ground control points: road-marking corners seen in the reference frame.

Candidates are the corners of dashed lane-line segments and the ends of the
outer edge lines (see :mod:`dtdata.synth.road`) that the reference camera
sees at least 4 % of the image size inside its border. Farthest-point
sampling in the image picks a well-spread subset, which always spans more
than one marking line.
"""

from __future__ import annotations

import numpy as np

from dtdata.synth.camera import Camera
from dtdata.synth.road import RoadLayout
from dtdata.synth.shape import RoadShape

GCP = tuple[tuple[float, float], tuple[float, float]]
MIN_GCPS = 6
MAX_GCPS = 8
_BORDER = 0.04


def select_gcps(
    road: RoadLayout,
    camera: Camera,
    x_range: tuple[float, float],
    noise_px: float,
    rng: np.random.Generator,
    count: int = MAX_GCPS,
    shape: RoadShape | None = None,
) -> tuple[GCP, ...]:
    """Pick well-spread marking corners and their reference-frame pixels.

    Args:
        road: The road whose markings give the corners.
        camera: The reference (frame-0) camera.
        x_range: Range along the road (x, or s on a curved road) to look for corners in.
        noise_px: Standard deviation of Gaussian noise added to the pixels.
        rng: Source of that noise.
        count: How many points to pick (at least 6).
        shape: The road's centre line; ``None``: straight along x.

    Returns:
        ``((u, v), (x, y))`` pairs: pixels rounded to 0.01 px (after the noise),
        ground points rounded to 1 mm (exact on the straight road, whose
        markings lie on whole millimetres; on a curved road the corner is
        rounded to 1 mm first and that point projected for the pixel).

    Raises:
        ValueError: Fewer than 6 marking corners are in view.
    """
    corners = road.marking_corners(*x_range)
    if shape is None or shape.straight:
        world = corners
    else:
        world = np.round(np.column_stack(shape.to_world(corners[:, 0], corners[:, 1])), 3)
    lateral = corners[:, 1]
    w, h = camera.resolution
    depth = camera.to_camera(np.c_[world, np.zeros(len(world))])[:, 2]
    px = camera.project(np.c_[world, np.zeros(len(world))])
    mx, my = _BORDER * w, _BORDER * h
    inside = (
        (depth > 0)
        & (px[:, 0] > mx)
        & (px[:, 0] < w - 1 - mx)
        & (px[:, 1] > my)
        & (px[:, 1] < h - 1 - my)
    )
    world, px, lateral = world[inside], px[inside], lateral[inside]
    if len(world) < MIN_GCPS:
        raise ValueError(
            f"only {len(world)} road-marking corners are in view; at least {MIN_GCPS} are needed"
        )
    chosen = _spread(px, lateral, max(MIN_GCPS, min(count, len(world))))
    noise = (
        rng.normal(0.0, noise_px, size=(len(chosen), 2))
        if noise_px > 0
        else np.zeros((len(chosen), 2))
    )
    out = []
    for k, i in enumerate(chosen):
        u, v = px[i] + noise[k]
        out.append(
            (
                (round(float(u), 2), round(float(v), 2)),
                (round(float(world[i, 0]), 3), round(float(world[i, 1]), 3)),
            )
        )
    return tuple(out)


def _spread(px: np.ndarray, lateral: np.ndarray, count: int) -> list[int]:
    """Farthest-point sampling, starting at the point nearest the top-left corner.

    ``lateral`` is each point's offset across the road, which tells the marking lines apart.
    """
    chosen = [int(np.argmin(np.hypot(px[:, 0], px[:, 1])))]
    dist = np.hypot(*(px - px[chosen[0]]).T)
    while len(chosen) < count:
        # Until two marking lines are used, prefer points off the first line.
        off_line = np.abs(lateral - lateral[chosen[0]]) > 0.5
        if not np.any(off_line[chosen]) and np.any(off_line):
            cand = np.where(off_line, dist, -1.0)
        else:
            cand = dist
        nxt = int(np.argmax(cand))
        chosen.append(nxt)
        dist = np.minimum(dist, np.hypot(*(px - px[nxt]).T))
    return chosen
