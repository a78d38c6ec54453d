# Training settings of dtdata's default vehicle detector (dtdata/models/vehicles.onnx).
# Retrain with (from the project root, with ../shared/data holding the DRIFT frames):
#   dtdata train-detector dtdata/models/vehicles.train.yaml --out vehicles.onnx
# Paths are relative to this file. A_frame_0027 is the test frame: never list it here.
images:
  - path: ../../../shared/data/drift/frame/A_frame_0000.jpg
    format: yolo-obb
    names: [bus, car, truck]
synthetic_share: 0.5
epochs: 30
steps_per_epoch: 250
batch: 16
crop: 256
lr: 0.003
width: 16
car_px_range: [12, 64]
score_threshold: 0.3
seed: 0
val_crops: 64
threads: 1
workers: 1
