# expect: 3:30: finetune.train.momentum: must be in [0, 1), got 1
include: ../../experiments/peg.yaml
finetune: {train: {momentum: 1.0}}
