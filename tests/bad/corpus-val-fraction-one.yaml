# expect: 3:35: pretrain.corpus.val_fraction: must be between 0 and 1 (both sides of the split need objects), got 1
include: ../../experiments/pretrain.yaml
pretrain: {corpus: {val_fraction: 1.0}}
