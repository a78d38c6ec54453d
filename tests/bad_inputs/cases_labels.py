"""Training labels given to `dtdata evaluate detections`: YOLO OBB, DOTA and CVAT files that are
malformed, boxes that are degenerate or outside the frame, classes without a name, and oriented
IoU asked of boxes that have no orientation."""

from __future__ import annotations

from pathlib import Path

from tests.bad_inputs import Assets, Case

_GOOD_OBB = "1 0.10 0.10 0.14 0.10 0.14 0.12 0.10 0.12\n"


def _obb(*lines: str, size: str = "1000x500", names: str | None = None):  # noqa: ANN202
    """A setup scoring ``bad.txt`` (YOLO OBB, the given lines) against a good label file."""

    def setup(folder: Path, assets: Assets) -> list[str]:
        (folder / "good.txt").write_text(_GOOD_OBB)
        (folder / "bad.txt").write_text("".join(lines))
        argv = ["evaluate", "detections", "bad.txt", "--format", "yolo-obb", "--truth", "good.txt",
                "--truth-format", "yolo-obb", "--frame-size", size]
        return argv + (["--names", names] if names else [])

    return setup


def _truth(name: str, text: str, fmt: str):  # noqa: ANN202
    """A setup scoring good YOLO OBB predictions against the truth file ``name`` in ``fmt``."""

    def setup(folder: Path, assets: Assets) -> list[str]:
        (folder / "good.txt").write_text(_GOOD_OBB)
        (folder / name).write_text(text)
        return ["evaluate", "detections", "good.txt", "--format", "yolo-obb", "--truth", name,
                "--truth-format", fmt, "--frame-size", "1000x500"]

    return setup


def _mot_with_oriented_kind(folder: Path, assets: Assets) -> list[str]:
    (folder / "pred.txt").write_text("1,-1,100,50,40,10,0.9\n")
    (folder / "good.txt").write_text(_GOOD_OBB)
    return ["evaluate", "detections", "pred.txt", "--truth", "good.txt", "--truth-format", "yolo-obb",
            "--frame-size", "1000x500", "--iou-kind", "oriented"]


def _cvat(shape: str) -> str:
    return f'<annotations><image id="0" name="a.jpg" width="1000" height="500">{shape}</image></annotations>\n'


CASES = [
    Case("obb-repeated-corners", _obb(_GOOD_OBB, "1 0.2 0.2 0.2 0.2 0.3 0.3 0.2 0.3\n"), 1,
         r"^Error: bad\.txt: line 2: degenerate box: corners 1 and 2 coincide; expected four distinct corners$"),
    Case("obb-tiny-box", _obb("0 0.5 0.5 0.5002 0.5 0.5002 0.5002 0.5 0.5002\n"), 1,
         r"^Error: bad\.txt: line 1: degenerate box: its corners enclose .* px²; expected at least 1 px²$"),
    Case("obb-corner-outside", _obb("1 0.95 0.1 1.05 0.1 1.05 0.2 0.95 0.2\n"), 1,
         r"^Error: bad\.txt: line 1: corner outside the frame: expected normalised coordinates in \[-0\.01, 1\.01\]"),
    Case("obb-eight-values", _obb("1 0.1 0.1 0.2 0.1 0.2 0.2 0.1\n"), 1,
         r"^Error: bad\.txt: line 1: expected 9 or 10 values \(class x1 y1 x2 y2 x3 y3 x4 y4 \[conf\], normalised to \[0, 1\]\), got 8"),
    Case("obb-eleven-values", _obb(_GOOD_OBB.strip() + " 0.9 7\n"), 1,
         r"^Error: bad\.txt: line 1: expected 9 or 10 values .*, got 11"),
    Case("obb-not-a-number", _obb("1 0.1 0.1 0.2 0.1 0.2 0.2 0.1 x\n"), 1,
         r"^Error: bad\.txt: line 1: 'x' is not a number; expected class x1 y1"),
    Case("obb-class-without-name", _obb("5 0.10 0.10 0.14 0.10 0.14 0.12 0.10 0.12\n", names="bus,car,truck"), 1,
         r"^Error: bad\.txt: line 1: class 5 is not in --names \(bus, car, truck\)$"),
    Case("obb-fractional-class", _obb("1.5 0.10 0.10 0.14 0.10 0.14 0.12 0.10 0.12\n"), 1,
         r"^Error: bad\.txt: line 1: class 1\.5 is not a class number"),
    Case("obb-confidence-above-one", _obb(_GOOD_OBB.strip() + " 1.7\n"), 1,
         r"^Error: bad\.txt: line 1: confidence 1\.7 is not in \[0, 1\]$"),
    Case("obb-no-frame-size", lambda folder, assets: _obb(_GOOD_OBB)(folder, assets)[:-2], 1,
         r"^Error: bad\.txt: YOLO boxes are normalised; the frame size is needed to read them$"),
    Case("dota-missing-class", _truth("P0001.txt", "gsd:0.1\n10 10 50 10 50 30 10 30\n", "dota"), 1,
         r"^Error: P0001\.txt: line 2: expected 9 or 10 values \(x1 y1 x2 y2 x3 y3 x4 y4 classname \[difficult\], in pixels\), got 8"),
    Case("dota-bad-difficult", _truth("P0001.txt", "10 10 50 10 50 30 10 30 car 2\n", "dota"), 1,
         r"^Error: P0001\.txt: line 1: difficult is '2'; expected 0 or 1$"),
    Case("dota-flat-box", _truth("P0001.txt", "10 10 50 10 50 10.01 10 10.01 car 0\n", "dota"), 1,
         r"^Error: P0001\.txt: line 1: degenerate box: its corners enclose .* px²"),
    Case("cvat-bad-rotation", _truth("a.xml", _cvat('<box label="car" xtl="0" ytl="0" xbr="40" ybr="20" rotation="left"/>'), "cvat-images"), 1,
         r"^Error: a\.xml: image 0 box: rotation='left' is not a number$"),
    Case("cvat-short-polygon", _truth("a.xml", _cvat('<polygon label="car" points="0,0;10,10"/>'), "cvat-images"), 1,
         r"^Error: a\.xml: image 0 polygon: points='0,0;10,10'; expected three or more 'x,y' pairs"),
    Case("oriented-iou-of-axis-boxes", _mot_with_oriented_kind, 2,
         r"^Error: --iou-kind oriented: PREDICTIONS \(mot\) have no oriented boxes; oriented boxes come from yolo-obb, dota"),
]
