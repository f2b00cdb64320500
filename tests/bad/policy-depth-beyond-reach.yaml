# expect: 3:20: evaluate.policy: sampler: depth_offsets_m must lie within the hand's reach
include: ../../experiments/peg.yaml
evaluate: {policy: {sampler: {depth_offsets_m: [0.0, 0.05]}}}
