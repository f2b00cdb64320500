# Learning curves of the base GQCNN-2.0: gqcnn's recipe (experiments/pretrain.yaml) and the
# alternatives, each on the same budget of 32,000 training samples, with the held-out objects'
# loss, balanced accuracy and ROC AUC every 4,000 samples (on 4,000 held-out datapoints; the
# full held-out split at the end). One corpus serves every variant. The variants: gqcnn's SGD
# as it is, with the positives weighted by the class ratio, with balanced batches; Adam, with
# and without balanced batches; and SGD with balanced batches without gqcnn's Gamma and
# correlated noise (symmetrisation only). scripts/learning-curves plots the result.
include: pretrain.yaml
pretrain:
  train:
    epochs: 1
    max_samples: 32000
    curve: {every_samples: 4000, val_datapoints: 4000}
sweep:
  zip:
    pretrain.train.optimizer: [sgd, sgd, sgd, adam, adam, sgd]
    pretrain.train.batches: [shuffled, shuffled, balanced, shuffled, balanced, balanced]
    pretrain.train.positive_weight: [1, 8.6, 1, 1, 1, 1]
    pretrain.train.base_lr: [0.01, 0.01, 0.01, 0.001, 0.001, 0.01]
    pretrain.train.augment:
      - &gqcnn {symmetrize: true, gamma_shape: 1000, correlated: {sigma: 0.005, rate: 0.5, grid_factor: 4}}
      - *gqcnn
      - *gqcnn
      - *gqcnn
      - *gqcnn
      - {symmetrize: true}
