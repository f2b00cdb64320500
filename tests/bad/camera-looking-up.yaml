# expect: 5:17: cameras.side.extrinsics: the camera at [0.6, 0.1, 0.7] looks along [-0.12309149097933272, -0.12309149097933272, 0.9847319278346619], away from the table (z = 0): it must be above the table and look down
include: ../../experiments/peg.yaml
cameras:
  side:
    extrinsics: {look_at: {position: [0.6, 0.1, 0.7], target: [0.5, 0.0, 1.5]}}
