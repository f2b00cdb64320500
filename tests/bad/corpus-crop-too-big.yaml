# expect: 3:32: pretrain.corpus.crop_size: crop size 700 px must be between 32 and the image's smaller side (600 px) of pretrain.corpus.camera
include: ../../experiments/pretrain.yaml
pretrain: {corpus: {crop_size: 700}}
