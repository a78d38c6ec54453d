"""Models shipped inside the package: the default learned vehicle detector.

- ``vehicles.onnx``: the model (see docs/model-card.md for its data,
  command, commit and figures);
- ``vehicles.train.yaml``: the settings ``dtdata train-detector`` trains it with.
"""
