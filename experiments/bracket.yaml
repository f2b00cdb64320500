# A second part beside the paper's peg: pick an L-bracket from the table and set it into a
# nest on a platform, its foot between two guide rails and its leg against a wall. Only grasps
# across the leg's width, above the rails, serve the task: across the leg's thickness a finger
# meets the wall, across the foot the rails. Everything else (gripper, robot, cameras, the
# policy and the fine-tune) is the peg's, on 100 frames per evaluation set.
include: peg-100.yaml
description: >-
  Task-specific grasps for an L-bracket set into a nest (a guide rail on each side of its foot,
  a wall behind its leg); the peg experiment's robot, cameras and training.

part:
  include: parts/bracket.yaml

# Picking: the bracket stands on its foot, as it comes from a tray, and is grasped from above.
# (Its most probable resting pose lies it on its side: from above the hand can then only take
# the 6 mm edges, which a horizontal place grasp rarely matches.) The rest of `pick` is the
# peg's.
pick:
  resting: {orientation: {rpy_deg: [0, 0, 0]}}

# The nest on a 10 cm platform in front of the robot, where the peg's fixture stands: the
# bracket stands on its foot 1 mm above the platform, the leg's outer face 0.5 mm from a 30 mm
# wall; the rails, 15 mm tall, leave 0.5 mm on either side of the foot. `rpy_deg` is written
# out: an included file's mappings merge key by key, so peg.yaml's [0, -90, 0] would stay.
place:
  part_pose: {position: [0.5, 0.3, 0.104], rpy_deg: [0, 0, 0]}
  obstacles:
    - {name: platform, size: [0.20, 0.20, 0.10], pose: {position: [0.5, 0.3, 0.05]}}
    - {name: wall, size: [0.020, 0.100, 0.030], pose: {position: [0.5505, 0.3, 0.115]}}
    - {name: rail +y, size: [0.060, 0.020, 0.015], pose: {position: [0.495, 0.3255, 0.1075]}}
    - {name: rail -y, size: [0.060, 0.020, 0.015], pose: {position: [0.495, 0.2745, 0.1075]}}
  sampling: {runs: 5, grasps_per_run: 40}

evaluate:
  models:
    - name: base
      title: Pre-trained GQCNN-2.0 (shipped base)
      model: {folder: ../models/gqcnn-2.0-base}
      crop_size: 96
    - name: finetuned
      title: Fine-tuned GQCNN (this part)
      model: finetuned
  sets:
    - name: same-camera
      title: "The training camera's extrinsics ({frames} frames)"
      camera: train
      frames: 100
      first_frame: 1000
    - name: other-camera
      title: "A different camera ({frames} frames)"
      camera: side
      frames: 100
      first_frame: 2000
