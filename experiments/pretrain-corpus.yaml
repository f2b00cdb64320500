# Learning curves of the base GQCNN-2.0 for the corpus's diversity: the same recipe
# (experiments/pretrain.yaml's) on corpora of the same nominal size (objects x 3 stable poses x
# 30 grasps x images per pose = 172,800 datapoints) that spread it over more objects and fewer
# views of each grasp, each trained on the same budget of 24,000 samples with the held-out
# objects' loss, balanced accuracy and ROC AUC every 4,000 samples (on 4,000 held-out
# datapoints; the full held-out split at the end). Each corpus holds out its own 20% of objects,
# all drawn from one procedural distribution. scripts/learning-curves plots the result.
include: pretrain.yaml
pretrain:
  train:
    epochs: 1
    max_samples: 24000
    curve: {every_samples: 4000, val_datapoints: 4000}
sweep:
  zip:
    pretrain.corpus.objects: [160, 480, 960]
    pretrain.corpus.images_per_pose: [12, 4, 2]
