"""The plugin registry imports on use and names what is available."""

from __future__ import annotations

import pytest

from dtdata.errors import RecipeError
from dtdata.registry import available, resolve


def test_resolve_known_plugins() -> None:
    assert resolve("tracker", "sort").__name__ == "SortTracker"
    assert "motion" in available("detector")


def test_unknown_plugin_lists_the_available_ones() -> None:
    with pytest.raises(RecipeError, match=r"unknown tracker 'nope'; available: .*sort"):
        resolve("tracker", "nope")


def test_every_registered_tracker_is_a_multi_tracker() -> None:
    from dtdata.track import MultiTracker, make_tracker

    for name in available("tracker"):
        assert isinstance(make_tracker(name), MultiTracker), name


def test_the_built_in_detector_is_built_through_the_registry(monkeypatch: pytest.MonkeyPatch, tmp_path) -> None:
    # A plugin registered under "motion" replaces the built-in detector in a build.
    import numpy as np

    from dtdata import registry
    from dtdata.detect import Detector
    from dtdata.detect.motion import MotionDetector
    from dtdata.stages.detection import motion_detector
    from dtdata.types import Detections

    made = []

    class Spy(MotionDetector):
        def __init__(self, *args, **kwargs) -> None:
            super().__init__(*args, **kwargs)
            made.append(self)

        def detect(self, frame_ref, index, valid=None) -> Detections:
            return Detections.empty(index, space="reference")

    monkeypatch.setitem(registry.PLUGINS["detector"], "motion", f"{__name__}:_SPY")
    monkeypatch.setitem(globals(), "_SPY", Spy)
    from dtdata.recipe import parse_recipe
    from dtdata.video.decode import VideoInfo

    flight = parse_recipe(
        {"dataset": {"name": "t"}, "flights": [{"id": "f", "synthetic": {"altitude": 50, "view": "top-down", "seconds": 1}}]}
    ).flights[0]
    info = VideoInfo(path=tmp_path / "v.mp4", width=64, height=48, fps=10.0, num_frames=10, codec="h264")
    det = motion_detector(flight, info, np.zeros((48, 64, 3), np.uint8), None, None)
    assert made == [det] and isinstance(det, Detector)
