"""Stabilisation: register every frame to the flight's reference frame.

Corner features are taken on the static part of the reference frame: inside
the road region of interest when one is given (the road plane, where a
homography is exact; buildings and trees beside it show parallax), away
from vehicles. Vehicles are masked out twice: boxes the caller knows (for
example detections of the reference frame) are left out from the start,
and once the first frames have been registered, pixels that differ from
the reference after warping (anything that moved) are masked and the
features taken again.

Each frame is tied to the reference itself, not to its neighbour, so errors
do not add up into drift: the features are followed from the reference into
the frame with pyramidal Lucas-Kanade optical flow (forward-backward
checked), starting from the previous frame's transform, and a RANSAC
homography maps the frame onto the reference. When the view has moved so
far that the reference features cover too little of the frame, the last
well-registered frame becomes a keyframe: new features are taken in it and
later frames are registered to it and, through its own tie, to the
reference (one extra step, not one per frame). The work runs at reduced
resolution and is scaled back to full-resolution pixels.

Every frame gets its quality: inlier count, median reprojection error of
the inliers in full-resolution pixels, and coverage (the share of the frame
inside the convex hull of the inliers). A frame whose quality falls below
the limits is marked ``ok=False`` and keeps the last good transform (and
anchor -1); it is never passed off as registered.

A drone that is not hovering is seen in two ways, and its frames are
flagged ``ok=False`` too, keeping their own transform and anchor:

- the reference has mostly left the view: less than ``min_view_share`` of
  the reference frame (of its region of interest, with a mask) is inside
  the frame, measured on a grid of reference points mapped into the frame
  (:func:`view_share`); such frames are flagged;
- one plane no longer explains the motion (parallax of a travelling camera
  over buildings and trees): over the last ``plane_frames`` frames, the
  median inlier error fills more than ``max_plane_error`` of the RANSAC
  band, or fewer than ``min_plane_share`` of the features followed are
  inliers; that frame and every later one are flagged.

The thresholds come from measurements (see :data:`MIN_VIEW_SHARE`,
:data:`MAX_PLANE_ERROR`): hovering synthetic flights with the strongest
drift and real 4K footage stay well inside them.

Example:
    >>> reg = Registrar(reference_bgr)  # doctest: +SKIP
    >>> t = reg.register(frame_bgr, index=1)  # doctest: +SKIP
    >>> t.H, t.ok, t.coverage  # frame pixels -> reference pixels  # doctest: +SKIP
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import cv2
import numpy as np

from dtdata.types import FrameTransform

__all__ = ["Registrar", "RegistrationLimits", "identity_transform", "transforms_table", "view_share"]

log = logging.getLogger(__name__)

# Frames after the reference at which moving pixels are masked and the
# reference features taken again.
_REFRESH_AFTER = 10
# Grey-level difference (after warping) above which a pixel counts as moved.
_MOTION_THRESHOLD = 25
# A hovering drone keeps most of the reference in view: the synthetic
# flights with the strongest drift (jitter 10) keep 62 % or more over 10 s
# at 30 m, 76 % at 50 m, 84 % at 80 m; real 4K footage keeps 100 %. Below
# half, the reference area has mostly left the view (jitter 10 at 30 m for
# 30 s and more gets there: 22 to 52 % at 30 s). Measured 2026-12-21.
MIN_VIEW_SHARE = 0.5
# One plane explains a hovering drone's view: the inliers' median error
# stays within a small part of the RANSAC band (at most 0.14 of it in the
# median over 10 frames on the synthetic flights, 0.05 on real 4K
# footage), and most features followed are inliers (0.45 and more in the
# median over 10 frames, even in dense traffic at 30 m, 0.95 on real 4K).
# A travelling camera over buildings fills the band with parallax (0.27 to
# 0.39 of it) or leaves most features off the plane. Measured 2026-12-21.
MAX_PLANE_ERROR = 0.2
MIN_PLANE_SHARE = 0.25
PLANE_FRAMES = 10
# Grid (columns, rows) of reference points the view share is measured on.
_SHARE_GRID = (64, 36)


@dataclass(frozen=True)
class RegistrationLimits:
    """Quality a frame's registration must reach to be trusted.

    Attributes:
        min_inliers: Fewest feature matches that agree with the homography.
        max_error_px: Largest median reprojection error of the inliers, in
            full-resolution pixels.
        min_coverage: Smallest share of the frame inside the inliers' convex
            hull; a homography fitted to one corner extrapolates badly.
        min_inlier_fraction: Fewest inliers as a share of the features
            followed; chance agreement on texture that does not match (a
            blurred or foreign frame) stays below a few per cent.
        keyframe_coverage: When a frame's inliers cover less than this share
            of what the reference's (or keyframe's) features span, the frame
            becomes a keyframe.
        min_view_share: Smallest share of the reference frame (of its region
            of interest, when the registrar has a mask) that a frame may
            still show; below it the drone is not hovering and the frame is
            flagged.
        max_plane_error: Largest median inlier error, as a share of the
            RANSAC threshold, that one plane may leave (over ``plane_frames``).
        min_plane_share: Smallest share of the followed features that one
            plane (the homography) must explain (over ``plane_frames``).
        plane_frames: Frames over which the medians of the two are taken;
            once either misses its limit, one plane no longer explains the
            motion: that frame and every later one are flagged.
    """

    min_inliers: int = 12
    max_error_px: float = 1.5
    min_coverage: float = 0.1
    min_inlier_fraction: float = 0.1
    keyframe_coverage: float = 0.6
    min_view_share: float = MIN_VIEW_SHARE
    max_plane_error: float = MAX_PLANE_ERROR
    min_plane_share: float = MIN_PLANE_SHARE
    plane_frames: int = PLANE_FRAMES


def identity_transform(frame: int) -> FrameTransform:
    """The transform of a frame that needs no registration (stabilisation off)."""
    return FrameTransform(frame=frame, H=np.eye(3), inliers=0, error_px=0.0, ok=True, coverage=1.0)


@dataclass
class _Anchor:
    """An image that frames are registered to: the reference or a keyframe."""

    frame: int
    grey: np.ndarray  # reduced resolution
    pts: np.ndarray  # (N, 2) features, reduced resolution
    to_ref: np.ndarray  # anchor(small) -> reference(small)
    last: np.ndarray  # last good frame(small) -> anchor(small)
    base_cov: float = 1.0  # coverage of the anchor's own features


class Registrar:
    """Registers frames of one flight to its reference frame.

    Args:
        reference: The reference frame, BGR uint8.
        max_width_px: Registration runs on frames scaled down to this width.
        max_features: Corner features taken in the reference frame.
        ransac_px: RANSAC inlier threshold in full-resolution pixels.
        mask: Optional uint8 mask of the reference (non-zero = usable for
            features), e.g. the road region of interest.
        exclude_boxes: Optional (N, 4) boxes ``x1, y1, x2, y2`` in reference
            pixels (vehicles) where no features are taken.
        limits: Quality limits for a trusted frame.
        reference_index: Frame index of the reference in the video.
        label: Prefix of log messages, e.g. the flight (``flights[0] (f1)``).
        full_size: ``(width, height)`` of the full-resolution frames when
            ``reference`` and the frames given to :meth:`register` are
            already reduced (grey or BGR, e.g. scaled while decoding); they
            are then used at the size given and ``max_width_px`` is not
            applied. Transforms and errors are still in full-resolution
            pixels. ``None``: frames are full resolution.
    """

    def __init__(
        self,
        reference: np.ndarray,
        max_width_px: int = 960,
        max_features: int = 800,
        ransac_px: float = 2.0,
        mask: np.ndarray | None = None,
        exclude_boxes: np.ndarray | None = None,
        limits: RegistrationLimits | None = None,
        reference_index: int = 0,
        label: str = "",
        full_size: tuple[int, int] | None = None,
    ) -> None:
        h, w = reference.shape[:2]
        if full_size is None:
            self.size = (w, h)
            self.scale = min(1.0, max_width_px / float(w))
            self._given_small = False
        else:
            self.size = (int(full_size[0]), int(full_size[1]))
            self.scale = w / float(self.size[0])
            self._given_small = True
        self.ransac_px = ransac_px
        self.max_features = max_features
        self.limits = limits or RegistrationLimits()
        self._label = f"{label}: " if label else ""
        grey = self._grey(reference)
        self._small_size = grey.shape[::-1]
        self._mask = self._small_mask(mask, exclude_boxes)
        pts = self._features(grey, self._mask)
        self._ref = _Anchor(reference_index, grey, pts, np.eye(3), np.eye(3), self._coverage(pts))
        self._keyframes: list[_Anchor] = []
        self._refreshed = False
        self._last_good: tuple[int, np.ndarray, np.ndarray] | None = None  # (frame, grey, H to ref)
        self._last_h = np.eye(3)  # last good frame(small) -> reference(small)
        self._share_pts = _grid_points(None if mask is None else self._small_mask(mask, None), self._small_size)
        self._plane: list[tuple[float, float]] = []  # (error / band, share on the plane) of recent frames
        self.plane_lost: int | None = None
        """Frame from which one plane no longer explained the motion (None: never)."""
        self.left_view: tuple[int, float] | None = None
        """First frame that showed less than ``min_view_share`` of the reference, and its share."""
        log.debug("registrar: %d reference features at scale %.3f", len(self._ref.pts), self.scale)

    @property
    def num_reference_features(self) -> int:
        """Features currently taken in the reference frame."""
        return len(self._ref.pts)

    # -- helpers ---------------------------------------------------------------

    def _grey(self, bgr: np.ndarray) -> np.ndarray:
        grey = cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY) if bgr.ndim == 3 else bgr
        if self._given_small:
            return grey
        if self.scale < 1.0:
            grey = cv2.resize(grey, None, fx=self.scale, fy=self.scale, interpolation=cv2.INTER_AREA)
        return grey

    def _small_mask(self, mask: np.ndarray | None, boxes: np.ndarray | None) -> np.ndarray:
        if mask is None:
            small = np.full(self._small_size[::-1], 255, np.uint8)
        else:
            small = cv2.resize(mask, self._small_size, interpolation=cv2.INTER_NEAREST)
            small = np.where(small > 0, 255, 0).astype(np.uint8)
        if boxes is not None and len(boxes):
            pad = 3
            for x1, y1, x2, y2 in np.asarray(boxes, float).reshape(-1, 4) * self.scale:
                cv2.rectangle(small, (int(x1) - pad, int(y1) - pad), (int(x2) + pad, int(y2) + pad), 0, -1)
        return small

    def _features(self, grey: np.ndarray, mask: np.ndarray | None) -> np.ndarray:
        pts = cv2.goodFeaturesToTrack(
            grey,
            maxCorners=self.max_features,
            qualityLevel=0.005,
            minDistance=max(4, int(grey.shape[1] / 120)),
            mask=mask,
            blockSize=7,
        )
        return pts.reshape(-1, 2).astype(np.float32) if pts is not None else np.zeros((0, 2), np.float32)

    def _to_full(self, h_small: np.ndarray) -> np.ndarray:
        s = np.diag([self.scale, self.scale, 1.0])
        H = np.linalg.inv(s) @ h_small @ s
        return H / H[2, 2]

    def _coverage(self, pts_small: np.ndarray) -> float:
        if len(pts_small) < 3:
            return 0.0
        hull = cv2.convexHull(pts_small.astype(np.float32))
        return float(cv2.contourArea(hull)) / float(self._small_size[0] * self._small_size[1])

    # -- registration ----------------------------------------------------------

    def _track(self, anchor: _Anchor, cur: np.ndarray) -> tuple[np.ndarray | None, int, float, float, int]:
        """Register ``cur`` to ``anchor``: (H cur->anchor, inliers, error px, coverage, features followed)."""
        if len(anchor.pts) < self.limits.min_inliers:
            return None, 0, float("nan"), 0.0, 0
        ref_pts = anchor.pts.reshape(-1, 1, 2)
        guess = cv2.perspectiveTransform(ref_pts.astype(np.float64), np.linalg.inv(anchor.last))
        guess = guess.astype(np.float32)
        lk = {"winSize": (21, 21), "maxLevel": 3}
        crit = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.01)
        nxt, st, _ = cv2.calcOpticalFlowPyrLK(
            anchor.grey, cur, ref_pts, guess.copy(), flags=cv2.OPTFLOW_USE_INITIAL_FLOW, criteria=crit, **lk
        )
        back, st2, _ = cv2.calcOpticalFlowPyrLK(
            cur, anchor.grey, nxt, ref_pts.copy(), flags=cv2.OPTFLOW_USE_INITIAL_FLOW, criteria=crit, **lk
        )
        fb = np.linalg.norm((back - ref_pts).reshape(-1, 2), axis=1)
        h, w = cur.shape[:2]
        p = nxt.reshape(-1, 2)
        inside = (p[:, 0] >= 0) & (p[:, 1] >= 0) & (p[:, 0] <= w - 1) & (p[:, 1] <= h - 1)
        good = (st.ravel() == 1) & (st2.ravel() == 1) & (fb < 1.0) & inside
        src, dst = p[good], anchor.pts[good]
        if len(src) < self.limits.min_inliers:
            return None, len(src), float("nan"), self._coverage(src), len(src)
        thr = max(0.5, self.ransac_px * self.scale)
        H, inl = cv2.findHomography(src, dst, cv2.RANSAC, thr, maxIters=2000, confidence=0.995)
        if H is None:
            return None, 0, float("nan"), 0.0, len(src)
        inl = inl.ravel().astype(bool)
        if inl.sum() >= 8:
            # Refine on the inliers by least squares (RANSAC keeps a minimal-sample fit).
            H2, _ = cv2.findHomography(src[inl], dst[inl], 0)
            if H2 is not None:
                H = H2
        proj = cv2.perspectiveTransform(src[inl].reshape(-1, 1, 2).astype(np.float64), H).reshape(-1, 2)
        err = float(np.median(np.linalg.norm(proj - dst[inl], axis=1))) / self.scale if inl.any() else float("nan")
        return H, int(inl.sum()), err, self._coverage(src[inl]), len(src)

    def _acceptable(self, n: int, err: float, cov: float, anchor: _Anchor) -> bool:
        lim = self.limits
        # A small region of interest caps the coverage: judge it against what
        # the anchor's own features span.
        min_cov = min(lim.min_coverage, 0.5 * anchor.base_cov)
        enough = n >= max(lim.min_inliers, lim.min_inlier_fraction * len(anchor.pts))
        return enough and np.isfinite(err) and err <= lim.max_error_px and cov >= min_cov

    def register(self, frame: np.ndarray, index: int) -> FrameTransform:
        """Register one frame (BGR) and return its transform to the reference.

        Args:
            frame: The frame, BGR uint8, the size of the reference.
            index: Its frame index (for logs and the result).

        Returns:
            The transform with its quality; ``ok=False`` (and the last good
            transform) when the registration cannot be trusted.
        """
        cur = self._grey(frame)
        ratio = self.limits.keyframe_coverage
        H, n, err, cov, followed = self._track(self._ref, cur)
        anchor = self._ref
        ref_ok = H is not None and self._acceptable(n, err, cov, anchor)
        if (not ref_ok or cov < ratio * anchor.base_cov) and self._keyframes:
            # The view has moved away from the reference: try the latest keyframe.
            kf = self._keyframes[-1]
            Hk, nk, errk, covk, fk = self._track(kf, cur)
            if Hk is not None and self._acceptable(nk, errk, covk, kf) and (not ref_ok or covk > cov):
                H, n, err, cov, followed, anchor = Hk, nk, errk, covk, fk, kf
        if H is None or not self._acceptable(n, err, cov, anchor):
            self._new_keyframe()
            return self._failed(index, n, err, cov)
        anchor.last = H
        h_ref = anchor.to_ref @ H
        self._last_h = h_ref
        self._last_good = (index, cur, h_ref)
        if anchor is self._ref and not self._refreshed and index - self._ref.frame >= _REFRESH_AFTER:
            self._mask_moving(cur, h_ref)
        if cov < ratio * anchor.base_cov:
            self._new_keyframe()
        share = self._view_share(h_ref)
        plane = n / followed if followed else 0.0
        hovering = self._hovering(index, share, err, plane)
        return FrameTransform(
            index, self._to_full(h_ref), n, err, ok=hovering, coverage=cov, anchor=anchor.frame
        )

    def _hovering(self, index: int, share: float, error_px: float, plane: float) -> bool:
        """False once the flight is seen not to hover at frame ``index``: the
        reference has mostly left the view, or one plane has stopped explaining
        the motion (from then on)."""
        lim = self.limits
        band = max(0.5, self.ransac_px * self.scale)
        if self.plane_lost is None and index != self._ref.frame:
            self._plane = [*self._plane[-(lim.plane_frames - 1):], (error_px * self.scale / band, plane)]
            if len(self._plane) >= lim.plane_frames:
                err, on = np.median(np.array(self._plane), axis=0)
                if err > lim.max_plane_error or on < lim.min_plane_share:
                    self.plane_lost = index
                    log.info(
                        "%sframe %d: one plane no longer explains the motion (median inlier error %.0f%% of "
                        "the RANSAC band, %.0f%% of the features on the plane); flagged from here on",
                        self._label, index, 100 * err, 100 * on,
                    )
        if share < lim.min_view_share and self.left_view is None:
            self.left_view = (index, share)
            log.info(
                "%sframe %d: only %.0f%% of the reference frame is still in view; flagged",
                self._label, index, 100 * share,
            )
        return share >= lim.min_view_share and self.plane_lost is None

    def _view_share(self, h_ref: np.ndarray) -> float:
        """Share of the reference grid points (inside the mask) that the frame
        with transform ``h_ref`` (frame -> reference, reduced pixels) shows."""
        try:
            inv = np.linalg.inv(h_ref)
        except np.linalg.LinAlgError:
            return 0.0
        return _view_share_of(inv, self._share_pts, self._small_size)

    def _mask_moving(self, cur: np.ndarray, h_ref: np.ndarray) -> None:
        """Leave out reference features on pixels that moved (vehicles)."""
        self._refreshed = True
        warped = cv2.warpPerspective(cur, h_ref, self._small_size, flags=cv2.INTER_LINEAR, borderValue=0)
        valid = cv2.warpPerspective(
            np.full_like(cur, 255), h_ref, self._small_size, flags=cv2.INTER_NEAREST, borderValue=0
        )
        a = cv2.GaussianBlur(self._ref.grey, (5, 5), 0)
        b = cv2.GaussianBlur(warped, (5, 5), 0)
        moving = ((cv2.absdiff(a, b) > _MOTION_THRESHOLD) & (valid > 0)).astype(np.uint8) * 255
        moving = cv2.dilate(moving, np.ones((9, 9), np.uint8))
        mask = self._mask.copy()
        mask[moving > 0] = 0
        pts = self._features(self._ref.grey, mask)
        if len(pts) >= 4 * self.limits.min_inliers:
            self._mask = mask
            self._ref.pts = pts
            self._ref.base_cov = self._coverage(pts)
            log.debug("registrar: %d reference features after masking moving pixels", len(pts))

    def _new_keyframe(self) -> None:
        """Make the last well-registered frame a keyframe with its own features."""
        if self._last_good is None:
            return
        frame, grey, h_ref = self._last_good
        if any(k.frame == frame for k in self._keyframes) or frame == self._ref.frame:
            return
        # Features only where the keyframe sees the reference's usable region.
        mask = cv2.warpPerspective(
            self._mask, np.linalg.inv(h_ref), self._small_size, flags=cv2.INTER_NEAREST, borderValue=255
        )
        pts = self._features(grey, mask)
        if len(pts) < self.limits.min_inliers:
            return
        self._keyframes.append(_Anchor(frame, grey, pts, h_ref, np.eye(3), self._coverage(pts)))
        self._keyframes = self._keyframes[-4:]
        log.info("%sframe %d became a keyframe (%d features)", self._label, frame, len(pts))

    def _failed(self, index: int, inliers: int, err: float, cov: float) -> FrameTransform:
        log.warning(
            "%sframe %d: registration degraded (%d inliers, error %.2f px, coverage %.2f); "
            "flagged, keeping the last good transform",
            self._label,
            index,
            inliers,
            err,
            cov,
        )
        return FrameTransform(
            index, self._to_full(self._last_h), inliers, err, ok=False, coverage=cov, anchor=-1
        )


def _grid_points(mask: np.ndarray | None, size: tuple[int, int]) -> np.ndarray:
    """Points of a :data:`_SHARE_GRID` over an image of ``size`` (w, h), those on ``mask`` (non-zero) only."""
    w, h = size
    gx, gy = _SHARE_GRID
    u, v = np.meshgrid((np.arange(gx) + 0.5) * w / gx, (np.arange(gy) + 0.5) * h / gy)
    pts = np.c_[u.ravel(), v.ravel()]
    if mask is not None:
        m = np.asarray(mask)
        keep = m[np.minimum(pts[:, 1].astype(int), m.shape[0] - 1), np.minimum(pts[:, 0].astype(int), m.shape[1] - 1)] > 0
        pts = pts[keep]
    return pts


def _view_share_of(ref_to_frame: np.ndarray, pts: np.ndarray, size: tuple[int, int]) -> float:
    """Share of the reference points ``pts`` that land inside a frame of ``size`` (w, h).

    A point whose image falls behind the camera (past the horizon) counts as
    out of view.
    """
    if not len(pts):
        return 1.0
    q = np.c_[pts, np.ones(len(pts))] @ np.asarray(ref_to_frame, float).T
    wq = q[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        x, y = q[:, 0] / wq, q[:, 1] / wq
    inside = (wq > 0) & (x >= 0) & (y >= 0) & (x <= size[0]) & (y <= size[1])
    return float(inside.mean())


def view_share(H: np.ndarray, size: tuple[int, int], mask: np.ndarray | None = None) -> float:
    """Share of the reference frame (or of ``mask`` on it) that a frame still shows.

    Args:
        H: The frame's homography to the reference (frame pixels -> reference pixels).
        size: ``(width, height)`` of the frames (and of the reference).
        mask: Optional uint8 mask of the reference (non-zero: counted), e.g. the
            region of interest.

    Returns:
        0 to 1; 1 for a frame that shows all of it.

    Example:
        >>> shifted = np.array([[1.0, 0, 160], [0, 1, 0], [0, 0, 1]])  # view moved half a frame right
        >>> round(view_share(shifted, (320, 180)), 2)
        0.5
    """
    try:
        inv = np.linalg.inv(np.asarray(H, float))
    except np.linalg.LinAlgError:
        return 0.0
    return _view_share_of(inv, _grid_points(mask, size), size)


def transforms_table(transforms: list[FrameTransform], fps: float, first: int = 0) -> dict[str, np.ndarray]:
    """Columns of the ``frames`` table (see ``schemas/frames.schema.json``).

    Args:
        transforms: One transform per frame of the recording, in order.
        fps: Frame rate, for the ``time`` column.
        first: Video frame index of the recording's frame 0.

    Returns:
        Column name -> array, ready for :func:`dtdata.validation.schema.to_arrow`.
    """
    n = len(transforms)
    H = np.array([t.H for t in transforms]).reshape(n, 9) if n else np.zeros((0, 9))
    frames = np.array([t.frame - first for t in transforms], dtype=np.int32)
    cols: dict[str, np.ndarray] = {
        "frame": frames,
        "time": frames / fps,
        "videoFrame": np.array([t.frame for t in transforms], dtype=np.int32),
        "registrationDegraded": np.array([not t.ok for t in transforms], dtype=bool),
        "inliers": np.array([t.inliers for t in transforms], dtype=np.int32),
        "errorPx": np.array([t.error_px for t in transforms], dtype=np.float64),
        "coverage": np.array([t.coverage for t in transforms], dtype=np.float64),
        "anchorFrame": np.array([t.anchor for t in transforms], dtype=np.int32),
    }
    for k in range(9):
        cols[f"h{k // 3 + 1}{k % 3 + 1}"] = H[:, k]
    return cols
