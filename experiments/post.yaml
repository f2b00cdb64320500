# A small symmetric part: a 12.7 mm (half-inch) square post inserted into a square hole with
# 1 mm of clearance, the peg's cell otherwise. Turned by 90 degrees the post is grasped just as
# well, and turned by 15 its jaw line still lies inside the friction cone, so the paper's 12
# turned negatives teach it nothing (issue 58: balanced accuracy 0.50); its datapoints are
# labelled by executing them (`build.labels: checked`), as experiments/assembly.yaml does.
# Its answer: docs/results/post.md.
include: peg.yaml
description: >-
  A 12.7 mm square post, 100 mm long, inserted upright into a 14.7 mm square hole: a small
  symmetric part whose turned grasps are as good as the grasp itself.

part:
  parts:
    - shape: {box: {size: [0.10, 0.0127, 0.0127]}}

# Picked standing on its end (stable pose 4, `orchestrate poses` lists the others), where the
# camera sees it as a square: turned by 90 degrees about the table normal a grasp is the same
# grasp. Lying on a face (`most_probable`) a turned grasp is another grasp.
pick:
  resting: {stable: 4}

# Standing in the hole (its axis along the world's z), 30 mm of it above the block.
place:
  part_pose: {position: [0.5, 0.3, 0.15], rpy_deg: [0, -90, 0]}
  obstacles:
    - {name: platform, size: [0.20, 0.20, 0.10], pose: {position: [0.5, 0.3, 0.05]}}
    - {name: block +y, size: [0.060, 0.02265, 0.070], pose: {position: [0.5, 0.318675, 0.135]}}
    - {name: block -y, size: [0.060, 0.02265, 0.070], pose: {position: [0.5, 0.281325, 0.135]}}
    - {name: block +x, size: [0.02265, 0.0147, 0.070], pose: {position: [0.518675, 0.3, 0.135]}}
    - {name: block -x, size: [0.02265, 0.0147, 0.070], pose: {position: [0.481325, 0.3, 0.135]}}
  sampling: {runs: 5, grasps_per_run: 40}

# Each pick grasp judged by the robot check at the place, and every datapoint by executing it.
label:
  method: feasibility
build:
  labels: checked

# 38% of its datapoints are positives (the turned copies that hold, where the paper's labels
# had 4.9%): weighted by the negatives' share over theirs (62/38) the loss is balanced, which
# lifts the validation balanced accuracy from 0.839 to 0.875 and the ROC AUC from 0.947 to
# 0.958 (docs/results/post.md).
finetune:
  train:
    positive_weight: 1.6

# The policy as experiments/assembly.yaml plans.
evaluate:
  policy:
    approach: table_normal
    depth_range: training
    sampler: {friction: 0.5, gripper_width_m: 0.08}
  sets:
    - name: same-camera
      title: "The training camera's extrinsics ({frames} frames)"
      camera: train
      frames: 20
      first_frame: 1000
    - name: other-camera
      title: "A different camera ({frames} frames)"
      camera: side
      frames: 20
      first_frame: 2000
