# expect: 3:34: evaluate.policy.depth_range: unknown value `trainig`, expected one of `sampler`, `training`
include: ../../experiments/peg.yaml
evaluate: {policy: {depth_range: trainig}}
