# The candidate base that was not shipped (docs/pretraining.md, "A base that ranks better and
# plans worse"): experiments/pretrain.yaml's recipe on its corpus spread over 960 objects with
# two views per stable pose (experiments/pretrain-corpus.yaml's best at 24,000 samples), three
# epochs. Held-out ROC AUC 0.725 and best balanced accuracy 0.669 against the shipped base's
# 0.697 and 0.644, but on the peg the base's task rate fell from 0.80 to 0.20 (Table 1) and from
# 0.60 to 0.28 (Table 2). About 50 minutes on 2 cores. To plan with it, ship it to a folder of
# its own: `EXPERIMENT=experiments/pretrain-many-objects.yaml scripts/ship-base-model DIR`.
include: pretrain.yaml
pretrain:
  corpus:
    objects: 960
    images_per_pose: 2
  train:
    epochs: 3
