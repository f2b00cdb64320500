# expect: 5:17: cameras.train.extrinsics: the camera position and its look-at point coincide
include: ../../experiments/peg.yaml
cameras:
  train:
    extrinsics: {look_at: {position: [0.5, 0.0, 0.7], target: [0.5, 0.0, 0.7]}}
