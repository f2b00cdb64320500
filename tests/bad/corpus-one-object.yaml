# expect: 3:30: pretrain.corpus.objects: must be at least 2, got 1
include: ../../experiments/pretrain.yaml
pretrain: {corpus: {objects: 1}}
