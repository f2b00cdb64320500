# expect: 3:21: sampler.friction: must be positive, got 0
include: ../../experiments/peg.yaml
sampler: {friction: 0}
