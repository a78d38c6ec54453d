"""Dataset: ground points of tracked vehicles in, the tables of a recording out.

Takes per-track ground positions (metres) with their boxes and gives:

- :mod:`dtdata.dataset.kinematics`: smoothed positions, velocities,
  accelerations and headings (RTS smoother or a moving average);
- :mod:`dtdata.dataset.lanes`: lanes (declared or inferred) and each row's
  ``laneId``, distance along and offset, with lane-change hysteresis;
- :mod:`dtdata.dataset.interactions`: neighbours and headways (DHW, THW, TTC);
- :mod:`dtdata.dataset.plausibility`: physical plausibility and neighbour
  consistency of trajectories in any format;
- :mod:`dtdata.dataset.stationary`: which vehicles stand still (parked or
  broken down), left alone by the lane fit and the checks for driving ones;
- :mod:`dtdata.dataset.tables`: the ``tracks`` and ``tracksMeta`` tables, and
  the one table of vehicle classes and sizes.
"""
