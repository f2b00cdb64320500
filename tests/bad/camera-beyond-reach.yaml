# expect: 5:38: cameras.train.extrinsics.look_at.position: must be lengths in metres within 100 m, got [0.5, 0.0, 700.0]
include: ../../experiments/peg.yaml
cameras:
  train:
    extrinsics: {look_at: {position: [0.5, 0.0, 700], target: [0.5, 0.0, 0.0]}}
