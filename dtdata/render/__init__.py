"""Pictures of a build: annotated video, plots and an HTML report.

- :func:`dtdata.render.video.render_video` draws boxes, ids, classes,
  speeds, trails, lane lines and GCPs on a recording's video and writes
  browser-playable H.264, streamed frame by frame.
- :mod:`dtdata.render.plots` draws the standard per-recording and
  per-dataset figures with matplotlib (headless, Agg).
- :func:`dtdata.render.report.write_report` writes one HTML page per
  dataset with its pictures beside it.

None of these modules is imported by ``import dtdata``; matplotlib is loaded
only when a plot is drawn.
"""
