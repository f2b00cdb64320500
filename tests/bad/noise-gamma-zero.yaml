# expect: 3:31: render.noise.gamma_shape: must be positive, got 0
include: ../../experiments/peg.yaml
render: {noise: {gamma_shape: 0}}
