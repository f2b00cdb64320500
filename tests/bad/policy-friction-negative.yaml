# expect: 3:20: evaluate.policy: sampler: friction must be positive
include: ../../experiments/peg.yaml
evaluate: {policy: {sampler: {friction: -1}}}
