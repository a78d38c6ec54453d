"""Foreground of the motion detector: pixels that differ from the background.

A frame is first corrected for a global change of brightness (gain); a pixel
is foreground above ``threshold``, or above ``low_threshold`` where it is
connected to one above ``threshold`` (hysteresis); a darker copy of the
background with the same colour and texture is shadow, not foreground. The
background is then updated slowly on road pixels only.
"""

from __future__ import annotations

import cv2
import numpy as np

from dtdata.detect.motion.split import (
    nonzero_pixels,
)

# Every n-th pixel (both axes) is used to estimate the global gain.
_GAIN_STRIDE = 8
# Pixels with a channel at or below this grey level (in the frame or the background) do not count
# towards the gain: the ratio of two dark levels is mostly noise.
_GAIN_MIN_LEVEL = 8
# Fewest pixels that estimate the gain; with fewer (a frame mostly outside the covered part), none is applied.
_GAIN_MIN_SAMPLES = 100
# A gain within this of 1 in every channel is taken as none (under 3 grey levels at white, well below
# ``low_threshold``), which saves correcting the frame or the background.
_GAIN_TOLERANCE = 0.01


# Margin (full-resolution px) around the foreground that the background update leaves out.
_ROAD_MARGIN_PX = 7
# The background is updated on every n-th frame (with n times the rate).
_UPDATE_EVERY = 5


# Least correlation of the frame's local texture with the background's where a pixel is taken for shadow.
_SHADOW_NCC = 0.5


# Side (half-resolution px) of the window over which texture is compared, and around a sure shadow pixel.
_TEXTURE_PX = 5
_SHADOW_WINDOW = np.ones((_TEXTURE_PX, _TEXTURE_PX), np.uint8)
# A shadow keeps the colour's direction: each channel's share of the sum differs from the background's
# by less than this (a few percent), as a shadow darkens every channel alike.
_SHADOW_CHROMA = 0.03
# Least texture (standard deviation, grey levels) of the background in the window for the texture test:
# flatter road shows no texture for a shadow to keep, and such pixels stay foreground.
_SHADOW_MIN_TEXTURE = 3.0
# A shadow keeps at least this share of the background's texture, darkened by its brightness ratio
# (paint on a vehicle replaces it).
_SHADOW_TEXTURE_KEPT = 0.8


# Every grey level in each of three channels: the table of a per-channel product.
_RAMP3 = np.repeat(np.arange(256, dtype=np.uint8)[None, :, None], 3, axis=2)


def _channel_min(a: np.ndarray) -> np.ndarray:
    """Least of the three channels of (N, 3) samples (as ``a.min(axis=1)``, several times faster)."""
    return np.minimum(np.minimum(a[:, 0], a[:, 1]), a[:, 2])


def _channel_max(a: np.ndarray) -> np.ndarray:
    """Largest of the three channels of (N, 3) samples (as ``a.max(axis=1)``)."""
    return np.maximum(np.maximum(a[:, 0], a[:, 1]), a[:, 2])


def _texture(
    a: np.ndarray, b: np.ndarray, k: int, correlate: bool
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Local standard deviations of two grey images in k x k windows and, with ``correlate``, their correlation."""
    fa, fb = a.astype(np.float32), b.astype(np.float32)
    ma, mb = cv2.blur(fa, (k, k)), cv2.blur(fb, (k, k))
    sa = np.sqrt(np.maximum(cv2.blur(fa * fa, (k, k)) - ma * ma, 0.0))
    sb = np.sqrt(np.maximum(cv2.blur(fb * fb, (k, k)) - mb * mb, 0.0))
    if not correlate:
        return sa, sb, None
    cov = cv2.blur(fa * fb, (k, k)) - ma * mb
    return sa, sb, cov / (sa * sb + 1e-3)


class Foreground:
    """The foreground and background-update steps of :class:`~dtdata.detect.motion.MotionDetector`."""

    def _gain(self, frame: np.ndarray, valid: np.ndarray | None) -> np.ndarray:
        """Per-channel brightness ratio frame / background over likely-road pixels."""
        s = _GAIN_STRIDE
        f = frame[::s, ::s].reshape(-1, 3).astype(np.float32)
        b = self.background[::s, ::s].reshape(-1, 3)
        ok = (_channel_min(b) > _GAIN_MIN_LEVEL) & (_channel_min(f) > _GAIN_MIN_LEVEL)
        if valid is not None:
            ok &= valid[::s, ::s].reshape(-1) > 0
        if ok.sum() < _GAIN_MIN_SAMPLES:
            return np.ones(3, np.float32)
        r = f[ok] / b[ok]
        # Most pixels are road; the median ratio ignores vehicles and shadows.
        return np.median(np.ascontiguousarray(r.T), axis=1).astype(np.float32)

    def foreground(self, frame_ref: np.ndarray, valid: np.ndarray | None = None) -> np.ndarray:
        """Binary foreground mask (uint8 0/255) of a reference-aligned frame."""
        return self._foreground(frame_ref, valid)[0]

    def _foreground(
        self, frame_ref: np.ndarray, valid: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray]:
        self.gain = self._gain(frame_ref, valid)
        g = self.gain
        if np.all(np.abs(g - 1.0) < _GAIN_TOLERANCE):
            bg = self._bg_u8
        else:
            # The same saturated products as multiplying every pixel, through a table per channel.
            bg = cv2.LUT(self._bg_u8, cv2.multiply(_RAMP3, (float(g[0]), float(g[1]), float(g[2]), 0.0)))
        c0, c1, c2 = cv2.split(cv2.absdiff(frame_ref, bg))
        diff = cv2.max(cv2.max(c0, c1), c2)  # uint8, grey levels
        m = (diff > self.low_threshold).view(np.uint8)
        if self.shadow_ratio is not None:
            ys, xs = nonzero_pixels(m)
            if len(ys):
                lo, hi = self.shadow_ratio
                fp, bp = frame_ref[ys, xs].astype(np.float32), bg[ys, xs].astype(np.float32)
                fs = fp[:, 0] + fp[:, 1] + fp[:, 2]
                bs = bp[:, 0] + bp[:, 1] + bp[:, 2] + 1e-3
                ratio = fs / bs
                # Colour direction unchanged: chromaticities agree within a few percent.
                chroma = _channel_max(np.abs(fp / (fs[:, None] + 1e-3) - bp / bs[:, None]))
                cand = (ratio >= lo) & (ratio <= hi) & (chroma < _SHADOW_CHROMA)
                if cand.any():
                    # A shadow keeps the road's texture, darkened; paint replaces it.
                    # Texture is measured at half resolution, which is plenty for it.
                    yc, xc = ys[cand], xs[cand]
                    sf, sb, ncc = _texture(
                        cv2.pyrDown(cv2.cvtColor(frame_ref, cv2.COLOR_BGR2GRAY)),
                        cv2.pyrDown(cv2.cvtColor(bg, cv2.COLOR_BGR2GRAY)),
                        _TEXTURE_PX,
                        correlate=self.view.correlate_shadows,
                    )
                    yh = np.minimum(yc // 2, sf.shape[0] - 1)
                    xh = np.minimum(xc // 2, sf.shape[1] - 1)
                    tex = sb[yh, xh]
                    # Its strength, darkened; seen obliquely also its pattern
                    # (the frame's texture follows the road's there), as the
                    # flat, darker side of a grey vehicle next to the edge of
                    # its roof varies as much as the road does. Where a window
                    # straddles the shadow's own edge the pattern is lost, so
                    # pixels that keep the strength within a window of ones
                    # that keep both count too.
                    kept = (tex > _SHADOW_MIN_TEXTURE) & (sf[yh, xh] >= _SHADOW_TEXTURE_KEPT * ratio[cand] * tex)
                    if ncc is not None:
                        sure = np.zeros(sf.shape, np.uint8)
                        sure[yh[kept], xh[kept]] = ncc[yh[kept], xh[kept]] >= _SHADOW_NCC
                        kept &= cv2.dilate(sure, _SHADOW_WINDOW)[yh, xh] > 0
                    m[yc[kept], xc[kept]] = 0
        m = m * np.uint8(255)
        if valid is not None:
            m &= valid
        if self.roi_mask is not None:
            m &= self.roi_mask
        m = cv2.morphologyEx(m, cv2.MORPH_OPEN, self._open)
        if self.low_threshold < self.threshold:
            # Hysteresis: keep weak regions only where they hold a strong pixel.
            n, labels = cv2.connectedComponents(m, connectivity=8)
            strong = labels[(diff > self.threshold) & (m > 0)]
            lut = np.zeros(n, np.uint8)
            lut[np.bincount(strong, minlength=n) > 0] = 255
            lut[0] = 0
            if n <= 256:
                m = cv2.LUT(labels.astype(np.uint8), np.pad(lut, (0, 256 - n)))
            else:
                m = np.take(lut, labels)
        m = cv2.morphologyEx(m, cv2.MORPH_CLOSE, self._close)
        return m, diff

    def _update_background(self, frame_ref: np.ndarray, fg: np.ndarray, valid: np.ndarray | None) -> None:
        if self.alpha <= 0:
            return
        self._since_update += 1
        if self._since_update < _UPDATE_EVERY:
            return
        self._since_update = 0
        road = cv2.bitwise_not(cv2.dilate(fg, self._road_kernel))
        for h in self._held:
            x1, y1, x2, y2 = h.box
            road[y1:y2, x1:x2] = 0
        if valid is not None:
            road &= valid
        # Follow the light in the background's own brightness (undo the gain).
        g = np.maximum(self.gain, 1e-3)
        target = frame_ref.astype(np.float32)
        if not np.all(np.abs(g - 1.0) < _GAIN_TOLERANCE):
            target = cv2.multiply(target, tuple(float(1.0 / x) for x in g) + (0.0,))
        cv2.accumulateWeighted(target, self.background, min(1.0, self.alpha * _UPDATE_EVERY), mask=road)
        self._bg_u8 = cv2.convertScaleAbs(self.background)
