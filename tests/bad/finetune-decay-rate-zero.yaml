# expect: 3:34: finetune.train.decay.rate: must be in (0, 1], got 0
include: ../../experiments/peg.yaml
finetune: {train: {decay: {rate: 0, every_epochs: 0.66}}}
