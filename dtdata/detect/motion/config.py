"""Settings of the motion detector, in one frozen record.

Pixel settings (``min_area_px``, ``morph_kernel_px``) are given in pixels of
the pictures the detector is handed; ``scale`` says how large those
pictures are against the full-resolution reference frame (``detector.scale``
of the recipe), so that the detector's own pixel constants (margins,
search radii, kernels), which are stated at full resolution, shrink with
it (:meth:`MotionConfig.px`).

Example:
    >>> MotionConfig(threshold=20.0).threshold
    20.0
    >>> MotionConfig(scale=0.5).px(15), MotionConfig(scale=0.5).kernel(15).shape
    (7.5, (7, 7))
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

__all__ = ["MotionConfig"]


@dataclass(frozen=True)
class MotionConfig:
    """What the motion detector is told; the recipe's ``detector`` block fills it.

    Attributes:
        threshold: Grey-level difference (0-255) that counts as foreground.
        low_threshold: Weaker difference that still counts where it is
            connected to a pixel above ``threshold`` (hysteresis), so vehicles
            of nearly the road's colour stay whole; ``None`` uses ``threshold``
            alone.
        min_area_px: Smallest blob area kept, in pixels.
        max_area_fraction: Largest blob area kept, as a fraction of the frame.
        morph_kernel_px: Size of the opening that removes speckle noise.
        min_area_m2: Smallest blob footprint kept, m² (with a ground mapping).
        max_vehicle_width_m: Blobs wider than this (m) are split across.
        max_car_length_m: Narrow blobs (under 2.2 m wide, so not a truck or
            bus) longer than this (m) are split along.
        update_seconds: Time constant (s) of the background update on road
            pixels; 0 turns the update off.
        fps: Frame rate, for ``update_seconds``.
        shadow_ratio: ``(low, high)`` brightness ratio to the background in
            which a pixel of unchanged colour is taken for shadow; ``None``
            turns shadow suppression off.
        hold_frames: Frames a vehicle that no longer differs from the
            background is held while its patch is unchanged; 0 turns it off.
        hold_ncc: Normalised cross-correlation (0-1) above which a held
            patch counts as unchanged.
        colour_cut: Without a camera model, split a too-long or too-wide blob
            with no thin place at its sharpest change of colour (vehicles
            touching nose to tail or side by side). Right for top-down views;
            off for oblique ones, where a vehicle's roof and sides differ in colour.
        scale: Size of the pictures against the full-resolution reference
            frame (1 = full resolution).
    """

    threshold: float = 30.0
    low_threshold: float | None = 12.0
    min_area_px: float = 60.0
    max_area_fraction: float = 0.05
    morph_kernel_px: int = 3
    min_area_m2: float = 1.0
    max_vehicle_width_m: float = 3.0
    max_car_length_m: float = 6.5
    update_seconds: float = 60.0
    fps: float = 30.0
    shadow_ratio: tuple[float, float] | None = (0.45, 0.9)
    hold_frames: int = 900
    hold_ncc: float = 0.8
    colour_cut: bool = True
    scale: float = 1.0

    def with_settings(self, **settings: object) -> MotionConfig:
        """A copy with some settings changed.

        Raises:
            TypeError: A name that is no setting (the message lists them).
        """
        names = {f.name for f in dataclasses.fields(self)}
        unknown = sorted(set(settings) - names)
        if unknown:
            raise TypeError(f"unknown motion detector setting(s) {', '.join(unknown)}; expected: {', '.join(sorted(names))}")
        return dataclasses.replace(self, **settings)

    def px(self, full_resolution_px: float) -> float:
        """A length stated in full-resolution pixels, in pixels of the detector's pictures."""
        return full_resolution_px * self.scale

    def px_int(self, full_resolution_px: float) -> int:
        """:meth:`px` as a whole number of pixels, at least 1 (a radius, a margin)."""
        return max(1, int(round(self.px(full_resolution_px))))

    def kernel(self, full_resolution_px: float) -> np.ndarray:
        """A square kernel of about :meth:`px` pixels, of odd size (an even one would shift by half a pixel)."""
        k = max(1, 2 * int(round((self.px(full_resolution_px) - 1.0) / 2.0)) + 1)
        return np.ones((k, k), np.uint8)
