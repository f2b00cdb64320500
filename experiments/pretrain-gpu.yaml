# The base GQCNN-2.0 at ten times the shipped corpus, for a GPU machine: the recipe of
# experiments/pretrain.yaml on CUDA. scripts/pretrain-gpu measures the machine's corpus and
# training rates first and sizes `corpus.objects` and `train.max_samples` to its time budget
# with --set; the values here are what an H100 was expected to reach in 8 minutes.
include: pretrain.yaml
pretrain:
  corpus:
    objects: 1600
  train:
    epochs: 10
    max_samples: 10000000
    device: cuda
    # A GPU's sums are not the CPU's to the last bit: its model is keyed by its numerics class
    # (docs/numerics.md), not the CPU's exact one.
    numerics: fast
  # One worker for the whole training: each chunk reloads the corpus (5 GB at this size).
  chunk_epochs: 10
