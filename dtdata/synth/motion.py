"""The hovering drone's camera over time: slow drift plus small jitter.

The frame-0 camera is the reference. At time ``t`` the camera is offset from
it in position (x, y, z in metres) and in yaw, pitch and roll (degrees). Each
offset is a sum of sinusoids, shifted so that it is zero at ``t = 0``:

* drift: a slow wander with periods of 70 to 140 s; at ``jitter = 1`` the
  camera moves about 0.5 to 1 m and turns about 0.5 degree in yaw over 10 s;
* jitter: four sinusoids of 0.3 to 3 Hz per axis, about 0.02 m and 0.02 degree
  RMS at ``jitter = 1``.

Both scale with ``jitter``; ``jitter = 0`` keeps the camera still.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dtdata.synth.camera import Camera

# Order of the offset components.
_AXES = ("x", "y", "z", "yaw", "pitch", "roll")
_JITTER_AMPLITUDE = np.array([0.015, 0.015, 0.01, 0.012, 0.012, 0.012])
_JITTER_TERMS = 4


@dataclass(frozen=True, eq=False)
class CameraPath:
    """Camera pose as a function of time.

    Attributes:
        reference: The frame-0 camera.
        position: World position of the reference camera centre.
        pitch: Reference pitch in degrees below the horizon.
        amplitude: (6, K) sinusoid amplitudes per offset component.
        omega: (6, K) angular frequencies in rad/s.
        phase: (6, K) phases in rad.

    Example:
        >>> import numpy as np
        >>> ref = Camera.from_pose((640, 360), (0.0, 0.0, 50.0), 90.0)
        >>> path = CameraPath.create(ref, (0.0, 0.0, 50.0), 90.0, 1.0, np.random.default_rng(0))
        >>> bool(np.allclose(path.camera_at(0.0).t, ref.t))
        True
    """

    reference: Camera
    position: np.ndarray
    pitch: float
    amplitude: np.ndarray
    omega: np.ndarray
    phase: np.ndarray

    @classmethod
    def create(
        cls,
        reference: Camera,
        position: tuple[float, float, float],
        pitch: float,
        jitter: float,
        rng: np.random.Generator,
    ) -> CameraPath:
        """Draw a drift and jitter motion for the reference camera.

        Args:
            reference: The frame-0 camera (its pose must equal ``position``, ``pitch``,
                yaw 0 and roll 0).
            position: Reference camera centre in world metres.
            pitch: Reference pitch in degrees below the horizon.
            jitter: Scale of drift and jitter; 0 gives a still camera.
            rng: Source of the random phases and amplitudes.
        """
        amp, omega, phase = [], [], []
        # Drift: horizontal wander along a random direction, slow height and angle changes.
        period = rng.uniform(70.0, 140.0, size=2)
        w = 2.0 * math.pi / period
        speed = rng.uniform(0.05, 0.1)
        side_speed = rng.uniform(0.0, 0.3) * speed
        theta = rng.uniform(0.0, 2.0 * math.pi)
        # A sinusoid with phase 0 has slope A*w at t = 0; pick A from the wanted speed.
        a_main, a_side = speed / w[0], side_speed / w[1]
        side_phase = rng.uniform(0.0, 2.0 * math.pi)
        drift_x = ([a_main * math.cos(theta), -a_side * math.sin(theta)], w, [0.0, side_phase])
        drift_y = ([a_main * math.sin(theta), a_side * math.cos(theta)], w, [0.0, side_phase])
        rates = [
            rng.uniform(-0.03, 0.03),  # z, m/s
            rng.choice([-1.0, 1.0]) * rng.uniform(0.03, 0.07),  # yaw, deg/s
            rng.uniform(-0.01, 0.01),  # pitch, deg/s
            rng.uniform(-0.01, 0.01),  # roll, deg/s
        ]
        drift = [drift_x, drift_y]
        for rate in rates:
            pw = 2.0 * math.pi / rng.uniform(70.0, 140.0)
            drift.append(([rate / pw, 0.0], np.array([pw, pw]), [0.0, 0.0]))
        for k in range(len(_AXES)):
            d_amp, d_w, d_phase = drift[k]
            j_w = 2.0 * math.pi * rng.uniform(0.3, 3.0, size=_JITTER_TERMS)
            j_phase = rng.uniform(0.0, 2.0 * math.pi, size=_JITTER_TERMS)
            j_amp = _JITTER_AMPLITUDE[k] * rng.uniform(0.6, 1.4, size=_JITTER_TERMS)
            amp.append(np.r_[d_amp, j_amp] * jitter)
            omega.append(np.r_[d_w, j_w])
            phase.append(np.r_[d_phase, j_phase])
        return cls(
            reference=reference,
            position=np.asarray(position, dtype=np.float64),
            pitch=float(pitch),
            amplitude=np.array(amp),
            omega=np.array(omega),
            phase=np.array(phase),
        )

    def offsets(self, time: float) -> np.ndarray:
        """The six pose offsets (x, y, z in m; yaw, pitch, roll in degrees) at ``time``."""
        s = np.sin(self.omega * time + self.phase) - np.sin(self.phase)
        return np.sum(self.amplitude * s, axis=1)

    def camera_at(self, time: float) -> Camera:
        """The camera at ``time`` seconds from the start of the clip."""
        if not np.any(self.amplitude):
            return self.reference
        o = self.offsets(time)
        return Camera.from_pose(
            self.reference.resolution,
            self.position + o[:3],
            pitch=self.pitch + o[4],
            yaw=o[3],
            roll=o[5],
        )
