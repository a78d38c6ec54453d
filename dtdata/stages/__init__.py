"""Stage runners: one public function per stage of a flight, from its recipe settings.

The stage packages (:mod:`dtdata.video`, :mod:`dtdata.detect`,
:mod:`dtdata.track`, :mod:`dtdata.geometry`, :mod:`dtdata.dataset`) know
nothing of recipes and never import each other. The runners here read a
:class:`~dtdata.recipe.Flight`'s settings, call the stage, and hand its typed
output (:mod:`dtdata.types`) on; :mod:`dtdata.pipeline` calls them in the
order of the walk of one flight. Benchmarks and tests run a single stage
through them:

- :mod:`~dtdata.stages.source`: the flight's video (a synthetic flight rendered
  once into the build cache);
- :mod:`~dtdata.stages.frames`: frame range, region mask, registration to the
  reference frame, background samples and background;
- :mod:`~dtdata.stages.detection`: the detector and its processing scale,
  detections in reference pixels (through the detection cache);
- :mod:`~dtdata.stages.tracking`: registration, detection and tracking of a
  flight, or its imported tracks;
- :mod:`~dtdata.stages.positions`: ground points and smoothed kinematics per track;
- :mod:`~dtdata.stages.tables`: geo columns, position uncertainty, lanes,
  neighbours and recordingMeta;
- :mod:`~dtdata.stages.manifest`: the recording's provenance.
"""
