# The crop size of the training crops (and so of the fine-tuned model's input), 64 to 160 px:
# the paper found 128 better than 64. Each variant is evaluated on 100 frames of each camera
# (peg-100.yaml); the base model's rows are shared by all variants (its crop is its own, 96 px),
# as are the sample, label and render stages. The sweep's report is reports/peg-crop-sweep/.
include: peg-100.yaml
sweep:
  grid:
    build.crop_size: [64, 96, 128, 160]
