"""The exact frame-to-reference homographies of a synthetic flight.

A synthetic flight's camera follows :class:`~dtdata.synth.motion.CameraPath`,
drawn from the spec's seed exactly as :func:`~dtdata.synth.render.render_flight`
draws it. For points on the road plane (z = 0) the map from frame ``t``'s
pixels to the reference frame's pixels is the homography
``G_ref @ inv(G_t)``, where ``G`` is a camera's ground-to-image homography.
Registration estimates are scored against it.

Example:
    >>> from dtdata.synth import SynthSpec
    >>> Hs = true_frame_homographies(SynthSpec(seconds=0.2, resolution=(320, 180)))
    >>> len(Hs), bool(abs(Hs[0] - __import__("numpy").eye(3)).max() < 1e-12)
    (6, True)
"""

from __future__ import annotations

import numpy as np

from dtdata.synth.camera import Camera
from dtdata.synth.motion import CameraPath
from dtdata.synth.render import reference_camera
from dtdata.synth.spec import SynthSpec

__all__ = ["camera_path", "true_frame_homographies", "registration_error_px"]


def camera_path(spec: SynthSpec) -> CameraPath:
    """The camera path that :func:`render_flight` uses for ``spec``."""
    seeds = np.random.SeedSequence(spec.seed).spawn(6)
    rng_camera = np.random.default_rng(seeds[0])
    ref, position = reference_camera(spec)
    return CameraPath.create(ref, position, spec.camera_pitch, spec.jitter, rng_camera)


def _frame_to_reference(ref: Camera, cam: Camera) -> np.ndarray:
    H = ref.ground_to_image_homography() @ np.linalg.inv(cam.ground_to_image_homography())
    return H / H[2, 2]


def true_frame_homographies(spec: SynthSpec) -> list[np.ndarray]:
    """Per frame, the exact 3x3 homography from its pixels to reference pixels (road plane)."""
    path = camera_path(spec)
    ref = path.reference
    return [_frame_to_reference(ref, path.camera_at(i / spec.fps)) for i in range(spec.num_frames)]


def registration_error_px(
    H_est: np.ndarray, H_true: np.ndarray, resolution: tuple[int, int], grid: int = 12
) -> float:
    """Mean distance in reference pixels between two frame-to-reference maps.

    Both maps are applied to a ``grid`` x ``grid`` lattice over the frame
    (5 % margin) and the mean distance of the mapped points is returned.
    """
    w, h = resolution
    u, v = np.meshgrid(np.linspace(0.05 * w, 0.95 * w, grid), np.linspace(0.05 * h, 0.95 * h, grid))
    p = np.c_[u.ravel(), v.ravel(), np.ones(u.size)]
    a = p @ np.asarray(H_est).T
    b = p @ np.asarray(H_true).T
    return float(np.mean(np.linalg.norm(a[:, :2] / a[:, 2:] - b[:, :2] / b[:, 2:], axis=1)))
