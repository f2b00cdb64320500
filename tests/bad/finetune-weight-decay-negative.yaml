# expect: 3:34: finetune.train.weight_decay: must not be negative, got -0.1
include: ../../experiments/peg.yaml
finetune: {train: {weight_decay: -0.1}}
