# expect: 3:37: evaluate.policy.elite_fraction: must be in (0, 1], got 1.5
include: ../../experiments/peg.yaml
evaluate: {policy: {elite_fraction: 1.5}}
