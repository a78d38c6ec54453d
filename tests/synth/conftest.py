"""Small synthetic flights rendered once per test session."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

from dtdata.synth import SynthResult, SynthSpec, render_flight

SMALL = (640, 360)


@pytest.fixture(scope="session")
def topdown_spec() -> SynthSpec:
    return SynthSpec(seconds=2.0, resolution=SMALL, seed=3)


@pytest.fixture(scope="session")
def topdown_run(
    tmp_path_factory: pytest.TempPathFactory, topdown_spec: SynthSpec
) -> tuple[SynthResult, list[tuple[int, int]]]:
    """A 2 s top-down flight at 640x360 into a folder that did not exist, and its progress calls."""
    calls: list[tuple[int, int]] = []
    out = tmp_path_factory.mktemp("topdown") / "nested" / "flight"
    res = render_flight(topdown_spec, out, progress=lambda d, t: calls.append((d, t)))
    return res, calls


@pytest.fixture(scope="session")
def topdown(topdown_run: tuple[SynthResult, list[tuple[int, int]]]) -> SynthResult:
    return topdown_run[0]


@pytest.fixture(scope="session")
def topdown_truth(topdown: SynthResult) -> pd.DataFrame:
    return pd.read_parquet(topdown.truth)


@pytest.fixture(scope="session")
def oblique(tmp_path_factory: pytest.TempPathFactory) -> SynthResult:
    spec = SynthSpec(view="oblique", seconds=2.0, resolution=SMALL, seed=5, density="dense")
    return render_flight(spec, tmp_path_factory.mktemp("oblique"))


@pytest.fixture(scope="session")
def still(tmp_path_factory: pytest.TempPathFactory) -> SynthResult:
    """A still camera (no jitter or drift), so the median frame is the empty road."""
    spec = SynthSpec(seconds=3.0, resolution=(320, 180), seed=11, jitter=0.0, altitude=30.0)
    return render_flight(spec, tmp_path_factory.mktemp("still"))


def decode(path: Path) -> list:
    """All frames of a video as BGR arrays."""
    import av

    with av.open(str(path)) as container:
        return [f.to_ndarray(format="bgr24") for f in container.decode(video=0)]
