# expect: 3:27: sampler.robust_samples: must be at least 1, got 0
include: ../../experiments/peg.yaml
sampler: {robust_samples: 0}
