# expect: 3:37: finetune.train.positive_weight: must be positive, got 0
include: ../../experiments/peg.yaml
finetune: {train: {positive_weight: 0}}
