"""A flight that is not hovering: the view travels away from the reference frame."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from dtdata.synth.encode import VideoWriter
from dtdata.video.decode import iter_frames
from tests.bad_inputs import Assets, Case, write_yaml


def _travelling(folder: Path, assets: Assets, px_per_frame: int, parallax: bool = False, **flight: object) -> list[str]:
    """The assets' flight as seen by a camera flying right at ``px_per_frame``: each
    frame shows the ground shifted left, new (never seen) ground coming in. With
    ``parallax``, roofs of three heights stand above the ground, moving 1.3, 1.6 and
    2 times as fast: no single plane explains the view."""
    rng = np.random.default_rng(5)
    frames = [img for _, img in iter_frames(assets.video, 0, 10**6)]
    h, w = frames[0].shape[:2]
    new_ground = cv2.GaussianBlur(rng.integers(0, 255, (h, w * 4, 3), dtype=np.uint8), (0, 0), 2.0)
    new_ground = cv2.normalize(new_ground, None, 40, 220, cv2.NORM_MINMAX)
    roofs = [(x + 35 * (r % 2), y, rng.integers(40, 255, (44, 52, 3), dtype=np.uint8))
             for r, y in enumerate((4, 64, 124)) for x in range(0, 1200, 70)] if parallax else []
    with VideoWriter(folder / "video.mp4", (w, h), 10.0, 16) as vw:
        for k, img in enumerate(frames):
            d = min(w, k * px_per_frame)
            out = np.empty_like(img)
            out[:, : w - d] = img[:, d:]
            out[:, w - d :] = new_ground[:, k * px_per_frame : k * px_per_frame + d]
            for i, (x, y, tex) in enumerate(roofs):
                u = x - int(round(k * px_per_frame * (1.3, 1.6, 2.0)[i % 3]))
                a, b = max(u, 0), min(u + tex.shape[1], w)
                if a < b:
                    out[y : y + tex.shape[0], a:b] = tex[:, a - u : b - u]
            vw.write(out)
    write_yaml(folder / "recipe.yaml", assets.recipe(**flight))
    return ["-q", "build", "recipe.yaml"]


# A refused flight leaves nothing behind: no build folder, no partial recording.
CASES = [
    # From frame 7 on less than half of the reference is in view: 13 of 20 frames flagged.
    Case(
        "moving-refused",
        lambda f, a: _travelling(f, a, 24),
        1,
        r"flights\[0\] \(f1\): .*video\.mp4 is not a hovering flight: from frame 7 on, only 4\d% .*end: 0\.70",
    ),
    # Roofs of three heights: one plane no longer explains the motion from frame 10 on.
    Case(
        "moving-parallax-refused",
        lambda f, a: _travelling(f, a, 3, parallax=True, stabilization={"max_degraded_fraction": 0.4}),
        1,
        r"flights\[0\] \(f1\): .*video\.mp4 is not a hovering flight: from frame 10 on, one ground plane "
        r"no longer explains the motion .*end: 1\.00",
    ),
]
