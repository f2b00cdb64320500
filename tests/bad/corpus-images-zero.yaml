# expect: 3:38: pretrain.corpus.images_per_pose: must be at least 1, got 0
include: ../../experiments/pretrain.yaml
pretrain: {corpus: {images_per_pose: 0}}
