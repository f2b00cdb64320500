# expect: 3:63: pretrain.train.augment.correlated.rate: must be between 0 and 1, got 2
include: ../../experiments/pretrain.yaml
pretrain: {train: {augment: {correlated: {sigma: 0.005, rate: 2, grid_factor: 4}}}}
