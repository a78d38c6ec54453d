"""Geometry: reference pixels to metres on the road plane, and how sure that is.

Takes GCPs (reference pixels with local metres, latitude/longitude or
distances), an optional lens model and boxes in reference pixels; gives:

- :mod:`dtdata.geometry.calibrate`: the GCP homography
  (:class:`~dtdata.geometry.calibrate.Calibration`) with per-GCP residuals;
- :mod:`dtdata.geometry.gcps`: latitude/longitude and distance GCPs in a
  local metric frame (pyproj);
- :mod:`dtdata.geometry.lens`: undistortion of image points;
- :mod:`dtdata.geometry.report`: the calibration report (residuals,
  leave-one-out errors, ROI span, warnings) and its picture;
- :mod:`dtdata.geometry.ground`: the camera recovered from the homography
  and the footprint centre of a box (where a vehicle touches the road);
- :mod:`dtdata.geometry.edges`: which edges of a track's boxes to trust
  before the footprint is kept (a neighbour's piece, a hidden bottom edge);
- :mod:`dtdata.geometry.uncertainty`: the standard deviation of each ground
  point from calibration and registration.
"""
