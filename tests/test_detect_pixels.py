"""The detector's fast pixel helpers give what the plain numpy / OpenCV forms give."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from dtdata.detect.motion.split import (
    _unseen_side,
    fill_holes,
    min_area_rect,
    nonzero_pixels,
    pixel_range,
)
from dtdata.video.background import median_background, modal_background


def _blob(rng: np.random.Generator) -> np.ndarray:
    """Pixels (K, 2) of one to three overlapping or separate ellipses, in random order half the time."""
    m = np.zeros((120, 160), np.uint8)
    for _ in range(int(rng.integers(1, 4))):
        centre = (int(rng.integers(20, 140)), int(rng.integers(20, 100)))
        axes = (int(rng.integers(0, 40)), int(rng.integers(0, 20)))
        cv2.ellipse(m, centre, axes, float(rng.uniform(0, 180)), 0, 360, 1, -1)
    ys, xs = np.nonzero(m)
    pts = np.stack([xs, ys], axis=1) + rng.integers(0, 3000, 2)
    return pts[rng.permutation(len(pts))] if rng.random() < 0.5 else pts


def test_min_area_rect_and_pixel_range_equal_those_of_every_pixel() -> None:
    rng = np.random.default_rng(5)
    for _ in range(500):
        pts = _blob(rng)
        assert min_area_rect(pts) == cv2.minAreaRect(pts.astype(np.float32))
        lo, hi = pixel_range(pts)
        np.testing.assert_array_equal(lo, pts.min(axis=0))
        np.testing.assert_array_equal(hi, pts.max(axis=0))
    single = np.array([[7, 9]])
    assert min_area_rect(single) == cv2.minAreaRect(single.astype(np.float32))


@pytest.mark.parametrize("dtype", [np.uint8, bool])
def test_nonzero_pixels_equal_numpy_nonzero(dtype: type) -> None:
    rng = np.random.default_rng(1)
    for share in (0.0, 0.01, 0.3, 1.0):
        mask = (rng.random((90, 130)) < share).astype(dtype)
        ys, xs = nonzero_pixels(mask)
        want_y, want_x = np.nonzero(mask)
        np.testing.assert_array_equal(ys, want_y)
        np.testing.assert_array_equal(xs, want_x)
        assert ys.dtype == np.int64 and xs.dtype == np.int64


def _mode_near(bins: np.ndarray, nb: int, among: np.ndarray) -> np.ndarray:
    """Samples (of ``among``) within one bin of the most frequent window of three bins."""
    counts = np.bincount(bins[among], minlength=nb)
    window = np.convolve(np.pad(counts, 1), [1, 1, 1], "valid")
    return among & (np.abs(bins - int(np.argmax(window))) <= 1)


def test_modal_background_is_the_mean_colour_of_the_most_frequent_bins() -> None:
    """Against a pixel-by-pixel reading of the definition (float64, so a few values may round apart):
    the most frequent grey bins, then among their samples the most frequent red-blue and
    green bins."""
    rng = np.random.default_rng(3)
    road = np.array([90, 100, 110], np.uint8)
    frames = []
    for _ in range(15):
        f = np.clip(road + rng.normal(0, 3, (10, 70, 3)), 0, 255).astype(np.uint8)
        # Vehicles of random colours pass over random pixels in a third of the samples.
        car = rng.random((10, 70)) < 0.33
        f[car] = rng.integers(0, 256, (int(car.sum()), 3))
        frames.append(f)
    got = modal_background(frames)
    stack = np.stack(frames).astype(np.float64)
    bins = np.minimum((stack @ [0.114, 0.587, 0.299] / 8).astype(int), 31)
    red_blue = np.minimum(((stack[..., 2] - stack[..., 0] + 256) / 32).astype(int), 15)
    green = np.minimum(((2 * stack[..., 1] - stack[..., 0] - stack[..., 2] + 512) / 64).astype(int), 15)
    want = np.empty_like(got)
    for y in range(10):
        for x in range(70):
            near = _mode_near(bins[:, y, x], 32, np.ones(len(frames), bool))
            near = _mode_near(red_blue[:, y, x], 16, near)
            near = _mode_near(green[:, y, x], 16, near)
            want[y, x] = np.clip(stack[near, y, x].mean(axis=0) + 0.5, 0, 255).astype(np.uint8)
    assert np.abs(got.astype(int) - want).max() <= 1
    assert (got == want).mean() > 0.99
    assert np.abs(np.median(got.reshape(-1, 3), axis=0) - road).max() <= 2


def test_a_vehicle_of_the_roads_grey_does_not_tint_the_modal_background() -> None:
    # An orange truck as bright as the road stands over the pixels in 40 % of
    # the samples: its samples fall in the road's grey bins, but not in its colour's.
    rng = np.random.default_rng(5)
    road = np.array([100, 100, 100], np.uint8)
    orange = np.array([0, 84, 196], np.uint8)  # BGR; grey level 108, in the road's window of bins
    assert abs(float(orange @ [0.114, 0.587, 0.299]) - 100) < 12
    frames = []
    for k in range(20):
        f = np.clip(road + rng.normal(0, 3, (8, 8, 3)), 0, 255).astype(np.uint8)
        if k % 5 in (1, 3):
            f[:] = orange
        frames.append(f)
    got = modal_background(frames).reshape(-1, 3).astype(int)
    assert np.abs(got - road).max() <= 4  # the mean of 12 samples with noise of 3 levels
    # The plain mean over the road's grey bins would be 40 levels off in blue and red.


def test_fill_holes_fills_only_what_the_outside_does_not_reach() -> None:
    img = np.zeros((9, 12), np.uint8)
    img[1:8, 1:11] = 255
    img[3, 3:6] = 0  # a hole
    img[4:6, 8] = 0  # another
    img[1:4, 10] = 0  # a notch open to the outside
    img[6, 2], img[7, 1] = 0, 0  # open to the outside through a corner: 4-connected, so still a hole
    out = fill_holes(img, 255)
    assert (out[3, 3:6] == 255).all() and (out[4:6, 8] == 255).all() and out[6, 2] == 255
    assert (out[1:4, 10] == 0).all() and out[7, 1] == 0
    assert ((out > 0) >= (img > 0)).all()
    # Against the plain definition: zeros not 4-connected to the border.
    n, lab = cv2.connectedComponents((img == 0).astype(np.uint8), connectivity=4)
    border = set(lab[0]) | set(lab[-1]) | set(lab[:, 0]) | set(lab[:, -1])
    holes = (img == 0) & ~np.isin(lab, list(border))
    assert ((out == 255) == ((img == 255) | holes)).all()



@pytest.mark.parametrize("method", ["modal", "median"])
def test_background_counts_only_the_samples_that_show_a_pixel(method: str) -> None:
    # A camera that drifts: the bottom rows of the reference frame are shown by 3 of
    # 10 samples; the other 7 hold the last row they show repeated (a warp's border).
    scene = np.full((40, 30, 3), (60, 140, 200), np.uint8)
    scene[30:] = (200, 200, 200)  # a white parked car at the bottom edge
    frames, valid = [], []
    for k in range(10):
        f = scene.copy()
        v = np.full((40, 30), 255, np.uint8)
        if k >= 3:
            f[30:] = f[29]
            v[30:] = 0
        frames.append(f)
        valid.append(None if k == 0 else v)
    build = modal_background if method == "modal" else median_background
    with_masks = build(frames, valid=valid)
    np.testing.assert_array_equal(with_masks, scene)
    # Without the masks the repeated row wins at the bottom.
    assert (build(frames)[30:] == scene[29]).all()
    # A pixel that no sample shows keeps what all samples hold.
    valid = [np.zeros((40, 30), np.uint8)] * 10
    np.testing.assert_array_equal(build(frames, valid=valid), build(frames))


def test_unseen_side_only_where_the_part_ends_on_road() -> None:
    # A part 20 px long whose lowest row is y = 29; its silhouette reaches down to y = 35.
    ys, xs = np.mgrid[20:30, 10:30]
    part = np.stack([xs.ravel(), ys.ravel()], axis=1)
    t, n = np.array([1.0, 0.0]), np.array([0.0, -1.0])  # r = -y: the road side is down
    fg = np.zeros((60, 60), np.uint8)
    fg[20:30, 10:30] = 255
    added = _unseen_side(part, t, n, -35.0, fg)
    assert added[:, 1].min() == 30 and added[:, 1].max() == 35
    assert set(np.unique(added[:, 0])) <= set(range(10, 30))
    # Below it a nearer vehicle, not road: that part is hidden there, nothing is added.
    fg[30:40, 5:35] = 255
    assert len(_unseen_side(part, t, n, -35.0, fg)) == 0
