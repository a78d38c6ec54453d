"""The built-in detector in oblique views: footprints without the height, and
vehicles whose silhouettes touch in the picture come out as separate boxes."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from dtdata.detect.motion import MotionDetector
from dtdata.detect.motion.split import Silhouettes
from dtdata.geometry.calibrate import fit_homography
from dtdata.geometry.ground import camera_from_calibration, reference_projection
from dtdata.stages.detection import make_detector
from dtdata.synth.camera import Camera

SIZE = (960, 540)
ALTITUDE = 30.0
PITCH = 50.0


def camera() -> Camera:
    back = ALTITUDE / math.tan(math.radians(PITCH))
    return Camera.from_pose(SIZE, (0.0, -back, ALTITUDE), PITCH)


def road(seed: int = 0) -> np.ndarray:
    """Textured grey asphalt."""
    rng = np.random.default_rng(seed)
    tex = cv2.GaussianBlur(rng.normal(0, 25, (SIZE[1], SIZE[0])).astype(np.float32), (0, 0), 1.2)
    grey = np.clip(110 + tex, 0, 255).astype(np.uint8)
    return cv2.cvtColor(grey, cv2.COLOR_GRAY2BGR)


def scene() -> tuple[Camera, np.ndarray, np.ndarray]:
    """The test camera, the empty road and a frame to draw vehicles on."""
    bg = road()
    return camera(), bg, bg.copy()


def one_vehicle(x: float, y: float, dims, body, roof):
    """One shaded cuboid on the road, its true box and the oblique detector's detections."""
    cam, bg, frame = scene()
    truth = draw(frame, cam, x, y, dims, body, roof)
    return truth, detector(bg, cam).detect(frame, 0)


def corners(x: float, y: float, dims: tuple[float, float, float]) -> np.ndarray:
    """Ground corners (8, 3) of a cuboid heading along +x; bottom four first."""
    length, width, height = dims
    out = []
    for z in (0.0, height):
        for a, b in ((1, 1), (1, -1), (-1, -1), (-1, 1)):
            out.append([x + a * length / 2, y + b * width / 2, z])
    return np.array(out)


def draw(img: np.ndarray, cam: Camera, x: float, y: float, dims, body, roof) -> np.ndarray:
    """Draw a shaded cuboid (sides darker than the roof); return its image box."""
    px = cam.project(corners(x, y, dims))
    hull = cv2.convexHull(np.round(px).astype(np.int32))
    cv2.fillConvexPoly(img, hull, tuple(float(c) * 0.6 for c in body))
    cv2.fillConvexPoly(img, np.round(px[4:]).astype(np.int32), tuple(float(c) for c in roof))
    return np.r_[px.min(axis=0), px.max(axis=0)]


def detector(
    bg: np.ndarray, cam: Camera, oblique: bool = True, headings: int = 0, hold_frames: int = 0
) -> MotionDetector:
    """The built-in detector for the test camera; ``headings``: single vehicles along +x seen before."""
    g = np.array([[-20.0, -5.0], [20.0, -5.0], [20.0, 15.0], [-20.0, 15.0], [0.0, 5.0]])
    cal = fit_homography(cam.project(np.c_[g, np.zeros(len(g))]), g)
    sil = None
    if oblique:
        geo = camera_from_calibration(cal, SIZE, "oblique", altitude=ALTITUDE)
        sil = Silhouettes(reference_projection(geo, cal.lens), cal.to_ground)
    det = MotionDetector(
        bg, to_ground=cal.to_ground, update_seconds=0, hold_frames=hold_frames, colour_cut=False, silhouettes=sil
    )
    for _ in range(headings):
        det.silhouettes.note_heading(np.array([1.0, 0.0]))
    return det


def iou(a: np.ndarray, b: np.ndarray) -> float:
    w = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    h = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = w * h
    return inter / ((a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter)


def two_cars_side_by_side() -> tuple[np.ndarray, np.ndarray, list[np.ndarray], Camera]:
    """A far white car and a near blue one in the next lane whose silhouettes touch."""
    cam, bg, frame = scene()
    far = draw(frame, cam, 1.0, 12.0, (4.5, 1.8, 1.5), (200, 200, 210), (235, 235, 240))
    near = draw(frame, cam, 0.5, 9.4, (4.4, 1.8, 1.5), (150, 60, 20), (170, 70, 25))
    return bg, frame, [far, near], cam


def test_two_cars_side_by_side_touch_in_the_picture() -> None:
    bg, frame, truth, cam = two_cars_side_by_side()
    # The premise: the near car's roof reaches the far car in the picture.
    assert truth[1][1] <= truth[0][3] + 1.0
    merged = detector(bg, cam, oblique=False).detect(frame, 0)
    assert len(merged) == 1


def test_two_cars_side_by_side_come_out_as_two_boxes() -> None:
    bg, frame, truth, cam = two_cars_side_by_side()
    d = detector(bg, cam).detect(frame, 0)
    assert len(d) == 2
    for t in truth:
        assert max(iou(t, b) for b in d.boxes) >= 0.7


def test_footprint_leaves_the_height_out() -> None:
    cam, bg, frame = scene()
    draw(frame, cam, 0.0, 8.0, (4.5, 1.8, 1.5), (40, 40, 200), (50, 50, 230))
    det = detector(bg, cam)
    mask = det.foreground(frame)
    ys, xs = np.nonzero(mask)
    pts = np.stack([xs, ys], axis=1)
    fp, core = det.silhouettes.footprint(pts)
    assert fp.length_m == pytest.approx(4.5, abs=0.5)
    assert fp.width_m == pytest.approx(1.8, abs=0.4)
    assert abs(fp.heading[0]) > 0.99
    # The whole blob, mapped to the ground, is far wider: roof and side lie beyond the car.
    g = det.to_ground(pts.astype(np.float64))
    assert np.ptp(g[:, 1]) > 2.8
    assert len(core) < len(pts)


def test_a_truck_stays_one_vehicle() -> None:
    truck, d = one_vehicle(0.0, 10.0, (12.0, 2.5, 3.5), (60, 60, 60), (220, 220, 220))
    assert len(d) == 1
    assert iou(truck, d.boxes[0]) >= 0.8


def test_erode_along_the_height_vector() -> None:
    # A 10 x 30 px bar swept 8 px up: eroding it by the same segment gives the bar back.
    ys, xs = np.mgrid[100:118, 50:80]
    pts = np.stack([xs.ravel(), ys.ravel()], axis=1)
    sil = Silhouettes(lambda p: np.asarray(p)[:, :2], lambda p: np.asarray(p, float))
    core = sil.erode(pts, np.array([0.0, -8.0]))
    assert core[:, 1].min() == 108 and core[:, 1].max() == 117
    assert len(core) == 10 * 30


def test_usual_heading_is_the_mean_of_single_vehicles() -> None:
    sil = Silhouettes(lambda p: np.asarray(p)[:, :2], lambda p: np.asarray(p, float))
    assert sil.usual_heading is None
    for a in (0.02, -0.02, math.pi + 0.01):
        sil.note_heading(np.array([math.cos(a), math.sin(a)]))
    assert abs(sil.usual_heading[0]) == pytest.approx(1.0, abs=1e-3)


def test_build_gives_oblique_flights_silhouettes(tmp_path) -> None:
    from dtdata.recipe import load_recipe
    from dtdata.synth import SynthSpec, render_flight
    from dtdata.video.decode import probe

    made = {}
    for view in ("oblique", "top-down"):
        out = tmp_path / view
        render_flight(SynthSpec(altitude=40, view=view, seconds=1, fps=5, resolution=(640, 360), seed=1), out)
        flight = load_recipe(out / "recipe.yaml").flights[0]
        info = probe(flight.video)
        cal = fit_homography([g.pixel for g in flight.gcps], [g.world for g in flight.gcps])
        bg = np.zeros((info.height, info.width, 3), np.uint8)
        made[view] = (make_detector(flight, info, bg, None, cal), cal)
    assert made["top-down"][0].silhouettes is None
    det, cal = made["oblique"]
    assert det.silhouettes is not None
    # A car's roof lies farther up the picture than its footprint, by about
    # its height over the ground size of a pixel and the sine of the pitch.
    g = cal.to_ground(np.array([[320.0, 180.0]]))[0]
    v = det.silhouettes.height_vector(g, 1.5)
    mpp = cal.metres_per_pixel((320.0, 180.0))
    assert v[1] < 0 and abs(v[0]) < 0.1 * abs(v[1])
    assert abs(v[1]) == pytest.approx(1.5 * math.cos(math.radians(PITCH)) / mpp, rel=0.35)


def truck_and_a_car_beyond_its_end(car_x: float) -> tuple[np.ndarray, np.ndarray, list[np.ndarray], Camera]:
    """A truck in the middle lane and a white car in the far lane at ``car_x`` (the truck spans 4 to 16 m)."""
    cam, bg, frame = scene()
    car = draw(frame, cam, car_x, 13.5, (4.5, 1.8, 1.5), (200, 200, 210), (235, 235, 240))
    truck = draw(frame, cam, 10.0, 10.0, (12.0, 2.5, 3.5), (30, 30, 160), (220, 220, 220))
    return bg, frame, [car, truck], cam


@pytest.mark.parametrize("car_x", [2.0, 3.0])
def test_a_car_beyond_a_trucks_end_is_its_own_box(car_x: float) -> None:
    # The car shows beyond the truck's front end, where the truck's roof does
    # not overhang its base, and above the truck's silhouette there.
    bg, frame, truth, cam = truck_and_a_car_beyond_its_end(car_x)
    assert truth[0][2] > truth[1][0] + 1.0  # the premise: one blob in the picture
    assert len(detector(bg, cam, oblique=False).detect(frame, 0)) == 1
    d = detector(bg, cam).detect(frame, 0)
    assert len(d) == 2
    for t in truth:
        assert max(iou(t, b) for b in d.boxes) >= 0.9
    # Both were cut from one blob: a tracker does not join them again.
    assert d.blob is not None and d.blob[0] == d.blob[1] >= 0


def test_separate_blobs_have_no_blob_id() -> None:
    bg, frame, truth, cam = truck_and_a_car_beyond_its_end(-6.0)
    d = detector(bg, cam).detect(frame, 0)
    assert len(d) == 2
    assert list(d.blob) == [-1, -1]


def tall_truck(frame: np.ndarray, cam: Camera, y: float = 10.0, holes: bool = False) -> np.ndarray:
    """A 3.9 m tall truck (the class's is 3.5 m) from 4 to 16 m; with ``holes``, a row of
    road-coloured gaps along the edge between its roof and its side."""
    bg = frame.copy()
    box = draw(frame, cam, 10.0, y, (12.0, 2.5, 3.9), (30, 30, 160), (220, 220, 220))
    if holes:
        px = cam.project(corners(10.0, y, (12.0, 2.5, 3.9)))
        # The roof's near long edge: between the top corners on the camera's side.
        a, b = sorted(px[4:], key=lambda p: p[1])[2:]
        for t in np.linspace(0.05, 0.95, 14):
            x, yy = np.round(a + t * (b - a) + (0, 2)).astype(int)
            frame[yy - 1 : yy + 2, x - 6 : x + 6] = bg[yy - 1 : yy + 2, x - 6 : x + 6]
    return box


def test_a_tall_truck_with_holes_stays_one_vehicle() -> None:
    cam, bg, frame = scene()
    truck = tall_truck(frame, cam, holes=True)
    d = detector(bg, cam).detect(frame, 0)
    assert len(d) == 1
    assert iou(truck, d.boxes[0]) >= 0.85


def test_a_tall_truck_keeps_its_roof_beside_a_car() -> None:
    # A car in the far lane shows above the truck's front end; the cut at the
    # top of a 3.5 m silhouette would leave a band of the 3.9 m truck's roof
    # to the car, whose box would then run along the whole truck.
    cam, bg, frame = scene()
    car = draw(frame, cam, 7.0, 16.5, (4.5, 1.8, 1.5), (20, 20, 20), (30, 30, 30))
    truck = tall_truck(frame, cam)
    assert len(detector(bg, cam, oblique=False).detect(frame, 0)) == 1
    d = detector(bg, cam, headings=1).detect(frame, 0)
    assert len(d) == 2
    for t in (car, truck):
        assert max(iou(t, b) for b in d.boxes) >= 0.8


def test_a_long_truck_and_its_cab_are_joined() -> None:
    # A 16 m truck whose cab is set off from its trailer by a line of pixels
    # nearly of the road's colour: two blobs, one vehicle. In the picture
    # its silhouette (with the lean of its roof) is longer than 18 m.
    cam, bg, frame = scene()
    dims = (16.0, 2.5, 3.8)
    truck = draw(frame, cam, 13.0, 10.0, dims, (30, 30, 160), (220, 220, 220))
    # Where the cab ends (2.2 m behind the front): down the near side and across the roof.
    x = 13.0 + 8.0 - 2.2
    px = np.round(cam.project(np.array([[x, 8.75, 0.0], [x, 8.75, dims[2]], [x, 11.25, dims[2]]]))).astype(int)
    gap = np.zeros(frame.shape[:2], np.uint8)
    cv2.polylines(gap, [px.reshape(-1, 1, 2)], False, 1, 2)
    frame[gap > 0] = np.clip(bg[gap > 0].astype(int) + 12, 0, 255).astype(np.uint8)
    d = detector(bg, cam, headings=20).detect(frame, 0)
    assert len(d) == 1
    assert iou(truck, d.boxes[0]) >= 0.9


def test_a_cars_roof_above_a_truck_is_its_own_box() -> None:
    # A car in the far lane behind the middle of a truck shows only a band of
    # its roof above the truck; its box reaches down behind the truck.
    cam, bg, frame = scene()
    car = draw(frame, cam, 10.0, 15.0, (4.5, 1.8, 1.5), (20, 20, 20), (30, 30, 30))
    truck = tall_truck(frame, cam)
    assert car[1] < truck[1] - 5 and car[3] > truck[1] + 10  # the premise: the car mostly hidden
    d = detector(bg, cam, headings=1).detect(frame, 0)
    assert len(d) == 2
    for t in (car, truck):
        assert max(iou(t, b) for b in d.boxes) >= 0.85
    assert d.blob is not None and d.blob[0] == d.blob[1] >= 0


def test_a_grey_cars_sides_are_no_shadow() -> None:
    # A grey car: its sides are a darker grey, of the road's colour, as a
    # shadow is, and over a window that takes in the edge of its roof they
    # vary as much as the road; but not in the road's pattern.
    truth, d = one_vehicle(0.0, 20.0, (4.5, 1.8, 1.5), (120, 120, 120), (175, 175, 175))
    assert len(d) == 1
    assert iou(truth, d.boxes[0]) >= 0.93  # its roof alone gives 0.8


def test_a_car_whose_lower_side_is_road_grey_keeps_its_place_below_a_truck() -> None:
    # A grey car in the near lane, its roof touching a red truck's side in the
    # picture, and its lower side (up to 1 m) as grey as the road: the blob
    # ends above where the car stands. Its silhouette is placed from the edge
    # between the truck's red and the car's grey, not from the blob's end (its
    # box used to reach up into the truck: IoU 0.34).
    cam, bg, frame = scene()
    truck = draw(frame, cam, 3.0, 12.6, (12.0, 2.5, 3.5), (30, 30, 160), (220, 220, 220))
    dims = (4.5, 1.8, 1.5)
    car = draw(frame, cam, 4.0, 8.7, dims, (150, 150, 150), (175, 175, 175))
    lower = np.round(cam.project(corners(4.0, 8.7, (dims[0], dims[1], 1.0)))).astype(np.int32)
    side = np.zeros(frame.shape[:2], np.uint8)
    cv2.fillConvexPoly(side, cv2.convexHull(lower), 1)
    roof = np.round(cam.project(corners(4.0, 8.7, dims))[4:]).astype(np.int32)
    cv2.fillConvexPoly(side, roof, 0)
    frame[side > 0] = bg[side > 0]
    assert len(detector(bg, cam, oblique=False).detect(frame, 0)) == 1
    d = detector(bg, cam, headings=5).detect(frame, 0)
    assert len(d) == 2
    for t in (car, truck):
        assert max(iou(t, b) for b in d.boxes) >= 0.85


NEAR_CAR = ((4.4, 1.8, 1.5), (150, 60, 20), (170, 70, 25))
FAR_VAN = ((7.0, 2.1, 2.6), (200, 200, 210), (235, 235, 240))


def queue(near_x: float = 0.5, van: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """A near car and, in the lane behind, a van whose lower part it hides: frame and true boxes."""
    cam, bg, frame = scene()
    far = draw(frame, cam, 2.0, 12.0, *FAR_VAN) if van else None
    near = draw(frame, cam, near_x, 9.4, *NEAR_CAR)
    return frame, near, far


def test_a_car_at_rest_is_taken_out_of_the_blob_of_a_van_stopping_behind_it() -> None:
    cam, bg, _ = scene()
    alone, near, _ = queue(van=False)
    both, _, far = queue()
    # Seen afresh (with the heading known), the pair is one box.
    fresh = detector(bg, cam, headings=3).detect(both, 0)
    assert len(fresh) == 1 and iou(near, fresh.boxes[0]) < 0.5
    det = detector(bg, cam, hold_frames=900)
    for i in range(3):  # the car has come to rest on its own
        assert len(det.detect(alone, i)) == 1
    for i in range(3, 6):  # the van stops behind it
        d = det.detect(both, i)
        assert len(d) == 2
        assert max(iou(near, b) for b in d.boxes) >= 0.9
        assert max(iou(far, b) for b in d.boxes) >= 0.9
    # The car drives off: the van is found on its own, and nothing is held where the car was.
    cam, _, van_only = scene()
    far = draw(van_only, cam, 2.0, 12.0, *FAR_VAN)
    d = det.detect(van_only, 6)
    assert len(d) == 1 and iou(far, d.boxes[0]) >= 0.9


def test_a_car_at_rest_inside_a_larger_blob_is_followed_as_it_creeps() -> None:
    cam, bg, _ = scene()
    det = detector(bg, cam, hold_frames=900)
    for i in range(3):
        det.detect(queue(van=False)[0], i)
    det.detect(queue()[0], 3)
    for i, x in enumerate((0.6, 0.7, 0.8), start=4):  # 10 cm (2 to 3 px) a frame
        frame, near, _ = queue(near_x=x)
        assert max(iou(near, b) for b in det.detect(frame, i).boxes) >= 0.93, x


def pixels(mask: np.ndarray) -> np.ndarray:
    ys, xs = np.nonzero(mask)
    return np.stack([xs, ys], axis=1)


def box_of(pts: np.ndarray) -> np.ndarray:
    return np.r_[pts.min(axis=0) - 0.5, pts.max(axis=0) + 0.5]


def test_a_far_car_reaches_down_behind_the_truck_that_hides_it() -> None:
    cam, bg, frame = scene()
    truck_only = bg.copy()
    tall_truck(truck_only, cam)
    car = draw(frame, cam, 10.0, 15.0, (4.5, 1.8, 1.5), (20, 20, 20), (30, 30, 30))
    truck = tall_truck(frame, cam)
    det = detector(bg, cam)
    near = det.foreground(truck_only) > 0
    band = pixels((det.foreground(frame) > 0) & ~near)  # what shows of the car above the truck
    near = pixels(near)
    fp = det.silhouettes.footprint(near)[0]
    assert iou(car, box_of(band)) < 0.6
    hidden = det.silhouettes.hidden_behind(band, near, fp)
    assert iou(car, box_of(np.concatenate([band, hidden]))) >= 0.85
    # Only pixels of the truck, within the car's extent along the road.
    assert len(hidden) and hidden[:, 0].min() >= car[0] - 2 and hidden[:, 0].max() <= car[2] + 2
    assert hidden[:, 1].min() >= truck[1]
    # A car seen whole (in the near lane, in front of the truck) hides nothing.
    cam, _, frame = scene()
    tall_truck(frame, cam)
    draw(frame, cam, 10.0, 6.5, *NEAR_CAR)
    whole = pixels((det.foreground(frame) > 0) & (det.foreground(truck_only) == 0))
    assert len(det.silhouettes.hidden_behind(whole, near, fp)) == 0


def truck_in_a_queue(others: bool = True) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
    """A truck in the middle lane (4 to 16 m) and, with ``others``, two silver cars in the far
    lane behind it, each showing only the upper part of it above the truck, and a car in the
    near lane ahead of it: the frame, the truck's box and the cars' boxes."""
    cam, _, frame = scene()
    silver = ((200, 200, 210), (235, 235, 240))
    behind = [draw(frame, cam, x, 15.0, (4.5, 1.8, 1.5), *silver) for x in (7.0, 13.5)] if others else []
    truck = draw(frame, cam, 10.0, 10.0, (12.0, 2.5, 3.5), (30, 30, 160), (220, 220, 220))
    ahead = [draw(frame, cam, 12.0, 6.5, *NEAR_CAR)] if others else []
    return frame, truck, behind + ahead


def test_cars_stopping_behind_a_truck_at_rest_reach_down_behind_it() -> None:
    # The truck is held inside the blob it forms with the others and taken
    # out of the mask; what is left of each car behind it is the part that
    # shows above it, and its box reaches down behind the truck.
    cam, bg, _ = scene()
    alone, truck, _ = truck_in_a_queue(others=False)
    det = detector(bg, cam, headings=1, hold_frames=900)
    for i in range(3):
        assert len(det.detect(alone, i)) == 1
    frame, _, cars = truck_in_a_queue()
    # Seen afresh, the queue is two boxes.
    assert len(detector(bg, cam, headings=1).detect(frame, 0)) == 2
    for i in range(3, 6):
        d = det.detect(frame, i)
        assert len(d) == 4
        for t in (truck, *cars):
            assert max(iou(t, b) for b in d.boxes) >= 0.85, i




SLOW_VAN = ((6.0, 2.1, 2.6), (200, 200, 210), (235, 235, 240))


def car_passing_a_van(i: int, piece: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Frame ``i`` of a car in the near lane (0.4 m a frame, 8 px) drawing level with a slower
    van in the far lane (0.1 m a frame); with ``piece``, a low 1.2 m piece just behind the car:
    the frame and the car's and the van's true boxes."""
    cam, _, frame = scene()
    far = draw(frame, cam, 2.0 + 0.1 * i, 12.0, *SLOW_VAN)
    x = -6.5 + 0.4 * i
    if piece:
        draw(frame, cam, x - 2.8, 9.4, (1.2, 1.6, 1.2), *NEAR_CAR[1:])
    return frame, draw(frame, cam, x, 9.4, *NEAR_CAR), far


def test_a_moving_car_is_followed_into_the_blob_it_forms_with_a_van_beside_it() -> None:
    # The car hides the van's lower part once they draw level. Seen afresh,
    # the pair is cut in the wrong place (the van's box IoU < 0.5). The car's
    # patch from when it was seen alone, looked for where its last step takes
    # it, is taken out of the blob; the van is what is left, and its box
    # reaches down behind the car.
    cam, bg, _ = scene()
    det = detector(bg, cam, hold_frames=900)
    for i in range(16):
        frame, near, far = car_passing_a_van(i)
        d = det.detect(frame, i)
        assert len(d) == 2, i
        if i >= 13:
            fresh = detector(bg, cam, headings=3).detect(frame, 0)
            assert max(iou(far, b) for b in fresh.boxes) < 0.5
            assert max(iou(near, b) for b in d.boxes) >= 0.9, i
            assert max(iou(far, b) for b in d.boxes) >= 0.9, i


def test_a_piece_left_beside_a_followed_car_is_not_a_vehicle() -> None:
    # What the followed car's patch does not cover (here a low piece behind
    # it, first seen once it is followed) is left when the car is taken out
    # of the blob. Under half a car's silhouette, it is not returned.
    cam, bg, _ = scene()
    det = detector(bg, cam, hold_frames=900)
    for i in range(16):
        frame, near, far = car_passing_a_van(i, piece=i >= 13)
        d = det.detect(frame, i)
        assert len(d) == 2, i
        assert max(iou(near, b) for b in d.boxes) >= 0.9, i
        assert max(iou(far, b) for b in d.boxes) >= 0.9, i
