# expect: 3:48: evaluate.policy.sampler.depth_offsets_m: must lie within the hand's reach, -0.0088 to 0.045 m under the nearest surface
include: ../../experiments/peg.yaml
evaluate: {policy: {sampler: {depth_offsets_m: [0.0, 0.05]}}}
