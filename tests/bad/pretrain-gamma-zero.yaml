# expect: 3:43: pretrain.train.augment.gamma_shape: must be positive, got 0
include: ../../experiments/pretrain.yaml
pretrain: {train: {augment: {gamma_shape: 0}}}
