# expect: 3:28: finetune.train.epochs: must be at least 1, got 0
include: ../../experiments/peg.yaml
finetune: {train: {epochs: 0}}
