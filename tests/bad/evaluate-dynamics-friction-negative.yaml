# expect: 3:33: evaluate.dynamics.friction: must be between 0 and 10, got -0.2
include: ../../experiments/peg.yaml
evaluate: {dynamics: {friction: -0.2}}
