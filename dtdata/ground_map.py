"""Mappings from reference pixels to ground metres, as every stage is handed them.

A stage that needs metres takes a plain callable, ``to_ground``: (N, 2)
reference pixels -> (N, 2) metres on the road plane (from the calibration's
homography, or a test's own). It never needs the calibration itself.

Example:
    >>> import numpy as np
    >>> metres_per_px(lambda p: p * 0.05, np.array([[10.0, 20.0]])).round(3)
    array([0.05])
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

__all__ = ["ToGround", "metres_per_px"]

#: (N, 2) reference pixels -> (N, 2) ground metres.
ToGround = Callable[[np.ndarray], np.ndarray]


def metres_per_px(to_ground: ToGround, px: np.ndarray) -> np.ndarray:
    """Ground size (m) of one pixel at each point of ``px`` (N, 2): the square
    root of the area that the pixel's unit square covers on the road, from
    the finite differences of ``to_ground`` (pixels (N, 2) -> metres (N, 2)).
    """
    p = np.asarray(px, np.float64).reshape(-1, 2)
    n = len(p)
    g = to_ground(np.concatenate([p, p + (1.0, 0.0), p + (0.0, 1.0)]))
    a, b = g[n : 2 * n] - g[:n], g[2 * n :] - g[:n]
    return np.sqrt(np.abs(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]))
