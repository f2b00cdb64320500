# expect: 3:31: render.placement.x_range: must be [low, high] with low <= high, got [0.6, 0.4]
include: ../../experiments/peg.yaml
render: {placement: {x_range: [0.6, 0.4], y_range: [-0.08, 0.08]}}
