# expect: 3:29: finetune.train.base_lr: must be positive, got -0.01
include: ../../experiments/peg.yaml
finetune: {train: {base_lr: -0.01}}
