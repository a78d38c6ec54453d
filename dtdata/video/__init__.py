"""Video: frames in, frames tied to the reference frame out.

Takes a video file (any container PyAV reads) and gives:

- :mod:`dtdata.video.decode`: frames streamed one at a time (PyAV, frame
  threads), the video's facts (:class:`~dtdata.video.decode.VideoInfo`) and
  its content hash;
- :mod:`dtdata.video.stabilize`: per frame the homography ``H_t`` from the
  frame to the reference frame (:class:`~dtdata.types.FrameTransform`),
  with its registration quality;
- :mod:`dtdata.video.warp`: frames and boxes warped between frame pixels,
  reference pixels and reduced pictures;
- :mod:`dtdata.video.background`: the background of a flight in reference
  pixels (per-pixel mode or median of sampled frames);
- :mod:`dtdata.video.reference`: the reference frame as a picture, optionally
  with a labelled pixel grid for reading GCP pixels off it.

Nothing here knows about vehicles.
"""
