"""The built-in detector on small made-up frames: light, shadows, merged blobs,
stopped vehicles, ROI, oriented boxes and classes."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from dtdata.detect.motion import MotionDetector

H, W = 240, 320
MPP = 0.1  # metres per pixel of the made-up ground mapping


def road(seed: int = 0) -> np.ndarray:
    """Textured grey asphalt."""
    rng = np.random.default_rng(seed)
    tex = cv2.GaussianBlur(rng.normal(0, 30, (H, W)).astype(np.float32), (0, 0), 1.2)
    grey = np.clip(110 + tex, 0, 255).astype(np.uint8)
    return cv2.cvtColor(grey, cv2.COLOR_GRAY2BGR)


def to_ground(px: np.ndarray) -> np.ndarray:
    return np.asarray(px, np.float64) * MPP


def car(img: np.ndarray, x: int, y: int, length: int = 45, width: int = 18, colour=(40, 40, 200)) -> np.ndarray:
    out = img.copy()
    out[y : y + width, x : x + length] = colour
    return out


def test_finds_a_car_after_the_light_changes() -> None:
    bg = road()
    det = MotionDetector(bg, to_ground=to_ground, update_seconds=0)
    frame = car(np.clip(bg.astype(np.float32) * 1.3, 0, 255).astype(np.uint8), 100, 100)
    d = det.detect(frame, 0)
    assert len(d) == 1
    np.testing.assert_allclose(d.boxes[0], [100, 100, 145, 118], atol=1)
    assert det.gain == pytest.approx(np.full(3, 1.3), abs=0.03)


def test_shadows_are_not_vehicles() -> None:
    bg = road(1)
    frame = bg.copy()
    frame[20:60, 200:260] = (bg[20:60, 200:260] * 0.6).astype(np.uint8)  # a shadow keeps the texture
    frame = car(frame, 40, 150, colour=(70, 70, 70))  # a dark-grey car: flat, no texture
    with_shadow = MotionDetector(bg, to_ground=to_ground, update_seconds=0).detect(frame, 0)
    assert len(with_shadow) == 1 and with_shadow.boxes[0][0] == pytest.approx(40, abs=1)
    without = MotionDetector(bg, to_ground=to_ground, update_seconds=0, shadow_ratio=None).detect(frame, 0)
    assert len(without) == 2


def test_side_by_side_vehicles_are_split_by_their_metric_size() -> None:
    bg = road(2)
    # 0.6 m apart, joined by a small bright patch between them (a mirror, a marking).
    frame = car(car(bg, 100, 100, colour=(40, 40, 200)), 100, 124, colour=(200, 60, 40))
    frame[118:124, 120:124] = (40, 40, 200)
    merged = MotionDetector(bg, update_seconds=0).detect(frame, 0)
    assert len(merged) == 1
    split = MotionDetector(bg, to_ground=to_ground, update_seconds=0).detect(frame, 0)
    assert len(split) == 2
    # Pixel centres at integers: a car drawn from pixel row 100 has its edge at 99.5.
    assert sorted(b[1] for b in split.boxes) == pytest.approx([99.5, 123.5], abs=3)
    assert list(split.labels) == ["car", "car"]


def test_a_queue_nose_to_tail_is_split_along() -> None:
    bg = road(3)
    frame = car(car(bg, 60, 100, colour=(40, 40, 200)), 105, 100, colour=(200, 60, 40))  # 9 m long, 1.8 m wide
    d = MotionDetector(bg, to_ground=to_ground, update_seconds=0).detect(frame, 0)
    assert len(d) == 2 and sorted(b[0] for b in d.boxes) == pytest.approx([59.5, 104.5], abs=2)


def test_a_truck_whose_roof_has_a_band_of_road_colour_stays_one_box() -> None:
    """Seen from above, pieces 0.3 m apart are one vehicle, even one wider than max_vehicle_width_m by its side."""
    bg = road(7)
    frame = car(bg, 60, 100, length=20, width=32, colour=(40, 40, 200))  # cab, 3.2 m wide with its side
    frame = car(frame, 83, 100, length=77, width=32, colour=(200, 200, 60))  # trailer, 3 px behind
    d = MotionDetector(bg, to_ground=to_ground, update_seconds=0).detect(frame, 0)
    assert len(d) == 1
    np.testing.assert_allclose(d.boxes[0], [60, 100, 160, 132], atol=1)


def test_a_truck_too_wide_by_its_side_is_not_cut_at_its_coupling() -> None:
    """A too-wide blob splits into side-by-side vehicles only: a cab joined to its trailer in line stays whole."""
    bg = road(8)
    frame = car(bg, 60, 100, length=20, width=32, colour=(40, 40, 200))
    frame = car(frame, 84, 100, length=76, width=32, colour=(40, 40, 200))
    frame[112:120, 80:84] = (40, 40, 200)  # the coupling: 0.8 m wide, thinner than the 1 m erosion
    d = MotionDetector(bg, to_ground=to_ground, update_seconds=0).detect(frame, 0)
    assert len(d) == 1
    np.testing.assert_allclose(d.boxes[0], [60, 100, 160, 132], atol=1)


def test_a_piece_too_small_for_a_vehicle_joins_its_car() -> None:
    """A 0.9 m² piece (below min_area_m2) 0.3 m behind a car is part of its box, not dropped."""
    bg = road(9)
    frame = car(bg, 100, 100, length=40, width=18)
    frame = car(frame, 143, 100, length=5, width=18, colour=(40, 40, 200))
    d = MotionDetector(bg, to_ground=to_ground, update_seconds=0).detect(frame, 0)
    assert len(d) == 1
    np.testing.assert_allclose(d.boxes[0], [100, 100, 148, 118], atol=1)
    # Alone, such a piece is no vehicle.
    alone = car(bg, 143, 100, length=5, width=18, colour=(40, 40, 200))
    assert len(MotionDetector(bg, to_ground=to_ground, update_seconds=0).detect(alone, 0)) == 0


def test_a_blob_cut_by_the_picture_border_is_not_split() -> None:
    """Seen from above, a long two-colour blob is cut in two, but not where the picture cuts it."""
    bg = road(10)

    def long_vehicle(x: int) -> np.ndarray:
        frame = car(bg, x, 100, length=35, width=20, colour=(40, 40, 200))
        return car(frame, x + 35, 100, length=55, width=20, colour=(200, 60, 40))  # 9 m by 2 m in all

    inside = MotionDetector(bg, to_ground=to_ground, update_seconds=0).detect(long_vehicle(100), 0)
    assert len(inside) == 2
    at_border = MotionDetector(bg, to_ground=to_ground, update_seconds=0).detect(long_vehicle(0), 0)
    assert len(at_border) == 1
    np.testing.assert_allclose(at_border.boxes[0], [0, 100, 90, 120], atol=1)


def test_a_stopped_car_absorbed_by_the_background_is_held_until_it_leaves() -> None:
    bg = road(4)
    det = MotionDetector(bg, to_ground=to_ground, update_seconds=0)
    parked = car(bg, 120, 80)
    for i in range(3):  # it has come to rest: the same box in consecutive frames
        assert len(det.detect(parked, i)) == 1
    # The background now holds the car (as a median over a long stop would).
    det._bg_u8 = parked.copy()
    held = det.detect(parked, 3)
    assert len(held) == 1 and held.boxes[0][0] == pytest.approx(120, abs=1)
    # It drives off (and the background is road again): the held car is dropped.
    det._bg_u8 = bg.copy()
    assert len(det.detect(bg, 4)) == 0


def test_roi_mask_limits_the_search() -> None:
    bg = road(5)
    roi = np.zeros((H, W), np.uint8)
    roi[:, : W // 2] = 255
    frame = car(car(bg, 20, 100), 220, 100)
    d = MotionDetector(bg, to_ground=to_ground, update_seconds=0, roi_mask=roi).detect(frame, 0)
    assert len(d) == 1 and d.boxes[0][0] == pytest.approx(20, abs=1)


def test_oriented_box_follows_the_vehicle() -> None:
    bg = road(6)
    frame = bg.copy()
    pts = cv2.boxPoints(((160, 120), (50, 20), 30.0)).astype(np.int32)
    cv2.fillConvexPoly(frame, pts, (30, 200, 200))
    d = MotionDetector(bg, to_ground=to_ground, update_seconds=0).detect(frame, 0)
    assert len(d) == 1
    cx, cy, length, width, angle = d.oriented[0]
    assert (cx, cy) == pytest.approx((160, 120), abs=1.5)
    assert length == pytest.approx(50, abs=3) and width == pytest.approx(20, abs=3)
    assert angle == pytest.approx(30, abs=3)


def _blurred_rectangle(x1: float, y1: float, x2: float, y2: float, contrast: float = 120.0) -> np.ndarray:
    """Difference picture of a rectangle with sub-pixel edges (pixel centres at integers), blurred."""
    ss = 10
    big = np.zeros((60 * ss, 80 * ss), np.float32)
    big[round((y1 + 0.5) * ss) : round((y2 + 0.5) * ss), round((x1 + 0.5) * ss) : round((x2 + 0.5) * ss)] = contrast
    img = cv2.resize(big, (80, 60), interpolation=cv2.INTER_AREA)
    return cv2.GaussianBlur(img, (0, 0), 1.0).astype(np.uint8)


def test_box_edges_sit_at_half_contrast_not_at_the_blur_margin() -> None:
    from dtdata.detect.motion.views import half_contrast_edges as _half_contrast_edges

    truth = (20.3, 15.2, 50.7, 35.9)
    diff = _blurred_rectangle(*truth)
    ys, xs = np.nonzero(diff > 12)
    pts = np.stack([xs, ys], 1)
    blob = np.array([xs.min() - 0.5, ys.min() - 0.5, xs.max() + 0.5, ys.max() + 0.5])
    # The thresholded blob reaches beyond the rectangle on every side ...
    assert np.all(np.abs(blob - truth) > 0.7)
    # ... its half-contrast edges do not.
    np.testing.assert_allclose(_half_contrast_edges(pts, diff), truth, atol=0.15)
    # A low-contrast vehicle (threshold at a third of its contrast) gives the same edges.
    dim = _blurred_rectangle(*truth, contrast=36.0)
    ys, xs = np.nonzero(dim > 12)
    np.testing.assert_allclose(_half_contrast_edges(np.stack([xs, ys], 1), dim), truth, atol=0.2)


def test_an_edge_against_a_neighbour_keeps_the_blob_boundary() -> None:
    from dtdata.detect.motion.views import half_contrast_edges as _half_contrast_edges

    diff = _blurred_rectangle(20.3, 15.2, 50.7, 35.9)
    diff[:, 51:60] = 120  # a neighbour touching the right edge
    ys, xs = np.nonzero(diff[:, :51] > 12)
    pts = np.stack([xs, ys], 1)
    box = _half_contrast_edges(pts, diff)
    assert box[2] == xs.max() + 0.5
    assert box[0] == pytest.approx(20.3, abs=0.15)
