# expect: 5:17: cameras.train.extrinsics: the camera at [0.5, 0.0, -0.5] looks along [0.0, 0.0, -0.9999999999999998], away from the table (z = 0): it must be above the table and look down
include: ../../experiments/peg.yaml
cameras:
  train:
    extrinsics: {look_at: {position: [0.5, 0.0, -0.5], target: [0.5, 0.0, -1.0]}}
