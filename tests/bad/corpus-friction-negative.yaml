# expect: 3:41: pretrain.corpus.sampler.friction: must be positive, got -0.5
include: ../../experiments/pretrain.yaml
pretrain: {corpus: {sampler: {friction: -0.5}}}
