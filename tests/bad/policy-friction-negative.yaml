# expect: 3:41: evaluate.policy.sampler.friction: must be positive, got -1
include: ../../experiments/peg.yaml
evaluate: {policy: {sampler: {friction: -1}}}
