# expect: 3:54: finetune.train.decay.every_epochs: must be positive, got 0
include: ../../experiments/peg.yaml
finetune: {train: {decay: {rate: 0.95, every_epochs: 0}}}
