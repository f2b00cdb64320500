# expect: 3:28: pretrain.train.epochs: must be at least 1, got 0
include: ../../experiments/pretrain.yaml
pretrain: {train: {epochs: 0}}
