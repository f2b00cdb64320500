# expect: 3:32: finetune.train.batch_size: must be at least 1, got 0
include: ../../experiments/peg.yaml
finetune: {train: {batch_size: 0}}
