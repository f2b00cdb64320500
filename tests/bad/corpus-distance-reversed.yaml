# expect: 3:42: pretrain.corpus.camera.distance_m: must be [low, high] with low <= high, got [0.8, 0.6]
include: ../../experiments/pretrain.yaml
pretrain: {corpus: {camera: {distance_m: [0.8, 0.6]}}}
