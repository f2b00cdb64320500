# The base GQCNN-2.0: a task-agnostic corpus in the manner of Dex-Net 2.0 (procedural objects
# in their stable poses, antipodal grasps labelled by robust Ferrari-Canny above 0.002, depth
# images from Dex-Net's camera distribution, crops split by object), trained with gqcnn's
# Dex-Net 2.0 recipe (SGD with momentum 0.9, lr 0.01 decaying 0.95 every 0.66 epochs, batches
# of 64, L2 5e-4, symmetrised crops) but for two changes the learning curves chose
# (experiments/pretrain-curves.yaml, docs/pretraining.md): batches half positive, and no Gamma or correlated
# noise on the crops (the noise shifts a crop's depth by about 2 cm but not the grasp's, the
# relation the label depends on). Two epochs (about 28 minutes here) as a chain of one-epoch
# stages, so a longer training reuses the epochs built. models/gqcnn-2.0-base/ is its result
# (scripts/ship-base-model).
description: >-
  Pretraining a task-agnostic base GQCNN-2.0 on procedural objects (no peg in the corpus).
seed: 20170707

pretrain:
  corpus:
    objects: 160
    shapes: {primitives: [1, 4], thickness_m: [0.015, 0.045], longest_m: 0.15}
    stable_poses: 3
    grasps_per_pose: 30
    images_per_pose: 12
    gripper_opening: 0.05
    sampler: {friction: 0.5, robust_samples: 25}
    max_approach_angle_deg: 15
    camera:
      distance_m: [0.65, 0.75]
      polar_deg: [0, 5]
      focal_px: [520, 530]
      width: 600
      height: 600
      planar_offset_m: 0.1
    crop_size: 96
    val_fraction: 0.2
  train:
    epochs: 2
    batch_size: 64
    base_lr: 0.01
    momentum: 0.9
    decay: {rate: 0.95, every_epochs: 0.66}
    weight_decay: 0.0005
    batches: balanced
    augment: {symmetrize: true}
    curve: {every_samples: 25000, val_datapoints: 4000}
  chunk_epochs: 1
