# expect: 3:38: render.camera_jitter.position_m: must not be negative, got -0.01
include: ../../experiments/peg.yaml
render: {camera_jitter: {position_m: -0.01}}
