"""The learned detector: a small CenterNet for oriented vehicle boxes, trained and shipped by dtdata.

- :mod:`~dtdata.detect.learned.detector`: inference from the ONNX file with
  onnxruntime (:class:`LearnedDetector`, ``detector: {name: learned}``);
- :mod:`~dtdata.detect.learned.decode`: output cells to oriented boxes;
- :mod:`~dtdata.detect.learned.scenes` and :mod:`~dtdata.detect.learned.samples`:
  synthetic scenes, crops of labelled images, augmentation, targets;
- :mod:`~dtdata.detect.learned.config`, :mod:`~dtdata.detect.learned.model`
  and :mod:`~dtdata.detect.learned.train`: the training run (torch, the
  ``train`` extra), checkpoints and the ONNX export.

Importing this package loads neither torch nor onnxruntime.
"""

from dtdata.detect.learned.detector import MODEL_FORMAT, LearnedDetector, default_model_path

__all__ = ["LearnedDetector", "MODEL_FORMAT", "default_model_path"]
