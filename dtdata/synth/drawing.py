"""Vehicles as shaded 3-D boxes: projection, image boxes and drawing.

Each vehicle's 8 box corners (and two quads on its top face) are projected
with the frame's camera. Visible faces are filled anti-aliased, the top
brightest and the sides shaded by a fixed sun, in painter's order (the
vehicle farthest from the camera first).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from dtdata.synth.camera import Camera
from dtdata.synth.traffic import TrafficState

_SHIFT = 4
_SCALE = 1 << _SHIFT
_LIMIT = 1e6
# Corner indices of the faces (points 0-3 bottom, 4-7 top, in the order
# front-left, front-right, rear-right, rear-left).
_FRONT, _BACK = (0, 1, 5, 4), (2, 3, 7, 6)
_RIGHT, _LEFT = (1, 2, 6, 5), (3, 0, 4, 7)
_TOP = (4, 5, 6, 7)
_SUN = np.array([-0.5, -0.6])  # horizontal direction towards the sun (unnormalised)
_SUN = _SUN / np.linalg.norm(_SUN)


@dataclass(frozen=True, eq=False)
class VehicleBoxes:
    """Vehicles as seen by one camera.

    Attributes:
        points: (n, 16, 2) pixel coordinates of each vehicle's local points.
        depth: (n, 16) depth of those points in front of the camera, m.
        box: (n, 4) axis-aligned box ``left, top, right, bottom`` of the 8
            corners, unclipped.
        clipped: (n, 4) the same box clipped to ``[0, w-1] x [0, h-1]``.
        visible: (n,) True where the clipped box has positive area and every
            corner is in front of the camera.
        visibility: (n,) clipped box area over unclipped box area.
    """

    points: np.ndarray
    depth: np.ndarray
    box: np.ndarray
    clipped: np.ndarray
    visible: np.ndarray
    visibility: np.ndarray


def project_vehicles(camera: Camera, state: TrafficState) -> VehicleBoxes:
    """Project every vehicle of ``state`` with ``camera``."""
    n = len(state)
    world = state.world_points().reshape(-1, 3)
    cam_pts = camera.to_camera(world)
    depth = cam_pts[:, 2].reshape(n, 16)
    with np.errstate(divide="ignore", invalid="ignore"):
        px = cam_pts @ camera.K.T
        px = (px[:, :2] / px[:, 2:3]).reshape(n, 16, 2)
    corners = px[:, :8]
    box = (
        np.concatenate([corners.min(axis=1), corners.max(axis=1)], axis=1)
        if n
        else np.zeros((0, 4))
    )
    w, h = camera.resolution
    lo = np.array([0.0, 0.0, 0.0, 0.0])
    hi = np.array([w - 1.0, h - 1.0, w - 1.0, h - 1.0])
    clipped = np.clip(box, lo, hi)
    cw, ch = clipped[:, 2] - clipped[:, 0], clipped[:, 3] - clipped[:, 1]
    front = np.all(depth[:, :8] > 0.1, axis=1)
    visible = front & (cw > 0) & (ch > 0) & np.all(np.isfinite(box), axis=1)
    area = (box[:, 2] - box[:, 0]) * (box[:, 3] - box[:, 1])
    with np.errstate(divide="ignore", invalid="ignore"):
        visibility = np.where(visible, np.clip(cw * ch / area, 0.0, 1.0), 0.0)
    return VehicleBoxes(px, depth, box, clipped, visible, visibility)


def _fill(image: np.ndarray, pts: np.ndarray, colour: np.ndarray) -> None:
    cv2.fillConvexPoly(image, pts, tuple(float(c) for c in colour), cv2.LINE_AA, _SHIFT)


def draw_vehicles(
    image: np.ndarray, camera: Camera, state: TrafficState, boxes: VehicleBoxes
) -> None:
    """Draw the visible vehicles into the BGR uint8 ``image`` in place."""
    idx = np.flatnonzero(boxes.visible)
    if idx.size == 0:
        return
    c = camera.center
    centre = np.c_[state.x[idx], state.y[idx], state.height[idx] / 2.0]
    order = idx[np.argsort(-np.linalg.norm(centre - c, axis=1), kind="stable")]
    for i in order:
        pts = np.round(np.clip(boxes.points[i], -_LIMIT, _LIMIT) * _SCALE).astype(np.int32)
        psi = state.heading[i]
        cos, sin = np.cos(psi), np.sin(psi)
        rel = c[:2] - (state.x[i], state.y[i])
        lx, ly = cos * rel[0] + sin * rel[1], -sin * rel[0] + cos * rel[1]
        half_l, half_w = state.length[i] / 2.0, state.width[i] / 2.0
        body, roof, quad_a, quad_b = state.colours[i]
        fwd = np.array([cos, sin])
        left = np.array([-sin, cos])
        hull = cv2.convexHull(pts[:8])
        _fill(image, hull, body * 0.45)
        faces = []
        if lx > half_l:
            faces.append((_FRONT, fwd))
        elif lx < -half_l:
            faces.append((_BACK, -fwd))
        if ly > half_w:
            faces.append((_LEFT, left))
        elif ly < -half_w:
            faces.append((_RIGHT, -left))
        for face, normal in faces:
            shade = 0.5 + 0.3 * max(0.0, float(normal @ _SUN))
            _fill(image, pts[list(face)], body * shade)
        _fill(image, pts[list(_TOP)], roof)
        _fill(image, pts[8:12], quad_a)
        _fill(image, pts[12:16], quad_b)
