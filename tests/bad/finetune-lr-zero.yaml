# expect: 3:29: finetune.train.base_lr: must be positive, got 0
include: ../../experiments/peg.yaml
finetune: {train: {base_lr: 0}}
