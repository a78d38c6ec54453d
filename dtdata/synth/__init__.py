"""Synthetic drone flights with exact ground truth.

:func:`render_flight` renders a hovering-drone clip of a two-way road,
straight or curved, with simulated traffic (IDM car following, MOBIL lane
changes), and writes the video, the exact per-frame truth, MOTChallenge
boxes and a recipe whose GCPs are road-marking corners. See
:mod:`dtdata.synth.render` for the ground frame and camera conventions,
:mod:`dtdata.synth.shape` for the curved road's coordinates and true lanes,
:mod:`dtdata.synth.truth` for the truth columns and
:mod:`dtdata.synth.vehicles` for the class ids.

Example:
    >>> import tempfile
    >>> from dtdata.synth import SynthSpec, render_flight
    >>> res = render_flight(SynthSpec(seconds=0.5, resolution=(320, 180)), tempfile.mkdtemp())
    >>> res.num_frames
    15
"""

from dtdata.synth.camera import Camera
from dtdata.synth.render import SynthResult, render_flight
from dtdata.synth.spec import SynthSpec
from dtdata.synth.vehicles import CLASSES, MOT_CLASS_IDS

__all__ = ["CLASSES", "MOT_CLASS_IDS", "Camera", "SynthResult", "SynthSpec", "render_flight"]
