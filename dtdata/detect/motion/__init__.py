"""The built-in motion detector: vehicles as blobs that differ from the background.

Its steps are modules of one idea each:

- :mod:`~dtdata.detect.motion.foreground`: gain, thresholds with hysteresis,
  shadows, and the slow background update on road pixels;
- :mod:`~dtdata.detect.motion.blobs`: joining pieces and cutting blobs too
  large for one vehicle (top-down and oblique);
- :mod:`~dtdata.detect.motion.split`: the geometry of cuts, and the
  silhouettes of vehicles seen obliquely;
- :mod:`~dtdata.detect.motion.hold`: vehicles held at rest, inside a queue's
  blob, or followed into a blob with a neighbour;
- :mod:`~dtdata.detect.motion.config`: :class:`MotionConfig`, its settings;
- :mod:`~dtdata.detect.motion.views`: the rules that differ between a view
  from straight above and an oblique view with a camera model;
- :mod:`~dtdata.detect.motion.detector`: :class:`MotionDetector`, which runs
  them frame by frame.

The background itself is made before detection, from frames sampled over the
flight (:mod:`dtdata.video.background`).
"""

from dtdata.detect.motion.config import MotionConfig
from dtdata.detect.motion.detector import MotionDetector

__all__ = ["MotionConfig", "MotionDetector"]
