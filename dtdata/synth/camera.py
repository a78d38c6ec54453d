"""A distortion-free pinhole camera looking at the ground plane.

Conventions:

* World: metres, right-handed, x along the road, y across it, z up, the
  road surface at z = 0.
* Camera axes (OpenCV): x right, y down, z forward along the optical axis.
  ``R`` and ``t`` map world points to camera points, ``X_cam = R @ X + t``.
* Pixels (OpenCV): origin top-left, u right, v down, pixel centres at
  integer coordinates; the principal point is the image centre
  ``((width - 1) / 2, (height - 1) / 2)``.
* Pose angles: ``pitch`` is the angle of the optical axis below the horizon
  (90 looks straight down). With ``yaw = 0`` the image u axis points along
  world +x and the camera looks towards +y (at pitch 90, image up is +y).
  ``yaw`` turns the camera about world z (counter-clockwise seen from
  above), ``roll`` about its optical axis.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

DIAGONAL_FOV_DEG = 83.0
"""Diagonal field of view of a DJI Mini 2-like camera."""


def intrinsics(
    resolution: tuple[int, int], diagonal_fov_deg: float = DIAGONAL_FOV_DEG
) -> np.ndarray:
    """Intrinsic matrix with square pixels and the principal point at the image centre.

    Args:
        resolution: ``(width, height)`` in pixels.
        diagonal_fov_deg: Field of view across the image diagonal.

    Returns:
        The 3x3 matrix K.

    Example:
        >>> K = intrinsics((1280, 720))
        >>> round(float(K[0, 0]), 1), float(K[0, 2])
        (830.0, 639.5)
    """
    w, h = resolution
    f = 0.5 * math.hypot(w, h) / math.tan(math.radians(diagonal_fov_deg) / 2.0)
    return np.array([[f, 0.0, (w - 1) / 2.0], [0.0, f, (h - 1) / 2.0], [0.0, 0.0, 1.0]])


def world_to_camera_rotation(
    pitch_deg: float, yaw_deg: float = 0.0, roll_deg: float = 0.0
) -> np.ndarray:
    """The rotation R (world to camera) of a camera with the given pose angles.

    Args:
        pitch_deg: Degrees below the horizon (90 = straight down).
        yaw_deg: Turn about world z.
        roll_deg: Turn about the optical axis.

    Returns:
        A 3x3 rotation matrix.
    """
    p = math.radians(pitch_deg)
    x_c = np.array([1.0, 0.0, 0.0])
    z_c = np.array([0.0, math.cos(p), -math.sin(p)])
    y_c = np.cross(z_c, x_c)
    cam_to_world = np.column_stack([x_c, y_c, z_c])
    r, y = math.radians(roll_deg), math.radians(yaw_deg)
    roll = np.array(
        [[math.cos(r), -math.sin(r), 0.0], [math.sin(r), math.cos(r), 0.0], [0.0, 0.0, 1.0]]
    )
    yaw = np.array(
        [[math.cos(y), -math.sin(y), 0.0], [math.sin(y), math.cos(y), 0.0], [0.0, 0.0, 1.0]]
    )
    return (yaw @ cam_to_world @ roll).T


def _frozen(a: Any, shape: tuple[int, ...], name: str) -> np.ndarray:
    arr = np.array(a, dtype=np.float64)
    if arr.shape != shape:
        raise ValueError(f"Camera.{name} must have shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"Camera.{name} must be finite")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class Camera:
    """A pinhole camera: intrinsics ``K``, pose ``R``, ``t`` and image size.

    Attributes:
        K: 3x3 intrinsic matrix.
        R: 3x3 rotation, world to camera.
        t: Translation, world to camera (``X_cam = R @ X + t``).
        resolution: ``(width, height)`` in pixels.

    Example:
        >>> cam = Camera.from_pose((1280, 720), position=(0.0, 0.0, 50.0), pitch=90.0)
        >>> cam.project([[0.0, 0.0, 0.0]]).round(2).tolist()
        [[639.5, 359.5]]
    """

    K: np.ndarray
    R: np.ndarray
    t: np.ndarray
    resolution: tuple[int, int]

    def __post_init__(self) -> None:
        object.__setattr__(self, "K", _frozen(self.K, (3, 3), "K"))
        object.__setattr__(self, "R", _frozen(self.R, (3, 3), "R"))
        object.__setattr__(self, "t", _frozen(self.t, (3,), "t"))
        w, h = self.resolution
        object.__setattr__(self, "resolution", (int(w), int(h)))

    @classmethod
    def from_pose(
        cls,
        resolution: tuple[int, int],
        position: Any,
        pitch: float,
        yaw: float = 0.0,
        roll: float = 0.0,
        diagonal_fov_deg: float = DIAGONAL_FOV_DEG,
    ) -> Camera:
        """A camera at ``position`` (world metres) with the given pose angles in degrees."""
        R = world_to_camera_rotation(pitch, yaw, roll)
        c = np.asarray(position, dtype=np.float64)
        return cls(intrinsics(resolution, diagonal_fov_deg), R, -R @ c, resolution)

    @property
    def center(self) -> np.ndarray:
        """The camera centre in world coordinates."""
        return -self.R.T @ self.t

    @property
    def focal_px(self) -> float:
        """Focal length in pixels."""
        return float(self.K[0, 0])

    def to_camera(self, points_world: Any) -> np.ndarray:
        """World points (N x 3) in camera coordinates (N x 3)."""
        p = np.asarray(points_world, dtype=np.float64).reshape(-1, 3)
        return p @ self.R.T + self.t

    def project(self, points_world: Any) -> np.ndarray:
        """Pixel coordinates (N x 2) of world points (N x 3).

        Points must lie in front of the camera (positive depth); others give
        meaningless pixels.
        """
        pc = self.to_camera(points_world) @ self.K.T
        return pc[:, :2] / pc[:, 2:3]

    def ground_to_image_homography(self) -> np.ndarray:
        """The 3x3 homography from ground-plane points ``(x, y, 1)`` (z = 0) to pixels."""
        H = self.K @ np.column_stack([self.R[:, 0], self.R[:, 1], self.t])
        return H / H[2, 2]

    def image_to_ground(self, pixels: Any) -> np.ndarray:
        """Ground points (N x 2, z = 0) seen at the given pixels (N x 2)."""
        px = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
        rays = np.c_[px, np.ones(len(px))] @ np.linalg.inv(self.K).T @ self.R
        c = self.center
        lam = -c[2] / rays[:, 2]
        return c[:2] + lam[:, None] * rays[:, :2]

    def to_dict(self) -> dict[str, Any]:
        """The camera as plain lists, for JSON."""
        return {
            "K": self.K.tolist(),
            "R": self.R.tolist(),
            "t": self.t.tolist(),
            "resolution": list(self.resolution),
        }
