"""Building: running the flights of a recipe and putting their outputs safely in place.

- :mod:`dtdata.building.executor`: flights as tasks (one process, a local
  pool, Ray), each with a *flight key* that says whether its recording is up
  to date;
- :mod:`dtdata.building.output`: build folders with a marker file, staged
  recordings swapped into place only when complete, atomic JSON writes;
- :mod:`dtdata.building.stage_cache`: cached stage results (tracking) keyed
  by everything they depend on.

The package is named ``building`` so that it never shadows the public
function :func:`dtdata.build`.
"""
