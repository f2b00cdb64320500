# The headline tables on evaluation sets large enough to say something (100 frames of each
# camera, peg-100.yaml) and over three training replicates: each renders its own 20 training
# frames and fine-tunes from its own seed, while the grasps, the evaluation frames and the
# base model's plans are shared. The sweep report (reports/peg-replicates/) pools each model's
# trials over the replicates and gives the range between them beside.
include: peg-100.yaml
sweep:
  grid:
    replicate: [0, 1, 2]
