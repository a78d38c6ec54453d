# The built-in demo: one synthetic flight, rendered on the fly, so it needs
# no downloads. Build it with:  dtdata build recipes/demo.yaml
# Paths are relative to this file: the build lands in build/demo/.
dataset:
  name: demo
  output: ../build/demo
  description: A synthetic 3+3-lane road seen straight down from 50 m.

defaults:
  anchor: auto
  tracker:
    name: bytetrack
    max_age: 10
    min_hits: 3
  smoothing:
    method: rts

flights:
  - id: demo01
    synthetic:
      altitude: 50
      view: top-down
      seconds: 8
      fps: 30
      resolution: 1280x720
      density: moderate
      seed: 1
    # GCPs are taken from the rendered scene (road-marking corners) when
    # none are given here, exactly as `dtdata synth` writes them.
    location:
      id: synthetic-straight-road
      speed_limit_kmh: 130
      date: "2026-12-14"
      start_time: "12:00"
