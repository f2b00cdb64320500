# expect: 3:18: render.frames: must be at least 1, got 0
include: ../../experiments/peg.yaml
render: {frames: 0}
