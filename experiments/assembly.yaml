# Three parts in assembly order, the paper's chained pick-and-place setups: the fixture block
# (a mesh) onto the platform, the peg into the block's hole, then a collar slid over the peg's
# top. Each step is an experiment of its own, labelled `assembly@<part>/...`: its part picked
# from the table, placed among the platform and the parts placed before it (never the later
# ones). The peg standing in the block's hole takes away most of its own grasps that were valid
# with the peg alone; the block, on the platform, loses those that reach below its bottom.
description: >-
  A block, a peg and a collar assembled in order: per step sample, label, render, build,
  fine-tune and evaluate, each place scene holding the fixture and the earlier parts.
seed: 2023

gripper: {opening: 0.08}

sampler:
  friction: 0.5
  robust_samples: 25

assembly:
  # T_world_assembly: where the peg task's fixture stood.
  pose: {position: [0.5, 0.3, 0.0]}
  # In the assembly frame; every step's place scene holds it.
  fixture:
    - {name: platform, size: [0.20, 0.20, 0.10], pose: {position: [0, 0, 0.05]}}
  parts:
    # 60 x 60 x 70 mm with a 12 mm square hole along z, standing on the platform. It is
    # presented standing as it is placed (stable pose 4, `orchestrate poses` lists them): lying
    # on a side (poses 0 to 3, each a little more probable) a grasp from above becomes one from
    # the side at the place, and only 8 to 10 of its 21 to 24 pick grasps keep the hand off the
    # platform there; standing, 26 of 26 do.
    - name: block
      part: {mesh: {file: parts/block.obj, unit: mm}}
      pose: {position: [0, 0, 0.135]}
      pick:
        position: [0.5, 0.0]
        resting: {stable: 4}
        sampling: {runs: 3, grasps_per_run: 10, max_approach_angle_deg: 20}
      place_sampling: {runs: 5, grasps_per_run: 40}
    # The paper's peg, thin end down in the hole, as experiments/peg.yaml places it.
    - name: peg
      part: {include: parts/peg.yaml}
      relative_to: block
      pose: {position: [0, 0, 0.015], rpy_deg: [0, -90, 0]}
      pick: {position: [0.5, 0.0], sampling: {runs: 3, grasps_per_run: 10, max_approach_angle_deg: 20}}
      place_sampling: {runs: 5, grasps_per_run: 40}
    # A square ring, 40 mm outside, 22 mm inside (1 mm round the peg's thick part), 25 mm
    # tall (the fingers grasp its outside above the block), on the block's top around the peg.
    - name: collar
      part:
        parts:
          - shape: {box: {size: [0.040, 0.009, 0.025]}}
            pose: {position: [0, 0.0155, 0]}
          - shape: {box: {size: [0.040, 0.009, 0.025]}}
            pose: {position: [0, -0.0155, 0]}
          - shape: {box: {size: [0.009, 0.022, 0.025]}}
            pose: {position: [0.0155, 0, 0]}
          - shape: {box: {size: [0.009, 0.022, 0.025]}}
            pose: {position: [-0.0155, 0, 0]}
      relative_to: block
      pose: {position: [0, 0, 0.0475]}
      pick: {position: [0.5, 0.0], sampling: {runs: 3, grasps_per_run: 10, max_approach_angle_deg: 20}}
      place_sampling: {runs: 5, grasps_per_run: 40}

# Each pick grasp judged by the robot check at its place pose rather than matched against
# sampled place grasps (the paper's `proximity`): place grasps sampled with the part alone
# spread over approaches the scene would block, so matching them undercounts what is valid
# alone, and the comparison below would find grasps "valid only in the scene". Checked, every
# grasp valid in the scene is valid alone.
label:
  method: feasibility
  tolerance: {position_m: 0.005, angle_deg: 10}
  # Each step labelled with its part alone too: what the earlier parts take away.
  compare_isolated: true

# The Panda of experiments/peg.yaml, level with the fixture.
robot:
  base: {position: [0.0, 0.3, 0.0]}
  margin: 0.0
  obstacles:
    - {name: camera, size: [0.18, 0.04, 0.04], pose: {position: [0.5, 0.0, 0.72]}}

cameras:
  train:
    intrinsics: primesense
    extrinsics: {look_at: {position: [0.5, 0.0, 0.7], target: [0.5, 0.0, 0.0]}}
  side:
    intrinsics: primesense
    extrinsics: {look_at: {position: [0.62, 0.1, 0.68], target: [0.5, 0.0, 0.0]}}

render:
  camera: train
  frames: 20
  placement: {x_range: [0.42, 0.58], y_range: [-0.08, 0.08]}
  # experiments/peg-holds.yaml's camera randomisation: the training frames from cameras moved
  # about the training camera, so that a network does not learn one viewpoint's image only.
  camera_jitter: {position_m: 0.15, target_m: 0.05}

# Every datapoint labelled by executing it (docs/assemblies.md): a grasp valid for the task
# that the hand does not hold is a negative, a turned copy that holds and places a positive.
build:
  labels: checked

# One network per step, each fine-tuned from the shipped base as experiments/peg.yaml does;
# the model `one` below is the same fine-tune on every step's datasets together.
finetune:
  base_model: ../models/gqcnn-2.0-base
  base_layer: conv2_2
  optimize_base_layers: false
  train:
    epochs: 60
    decay: {rate: 0.999, every_epochs: 0.66}

# The policy as experiments/peg-holds.yaml plans: the hand brought in along the table normal,
# the search's depths taken from each step's own training frames (a part's height is its own;
# one fixed range fits no three parts), and the Panda's 80 mm opening as the widest grasp it
# looks for (the policy's default, 50 mm, is narrower than the 60 mm block).
evaluate:
  policy:
    approach: table_normal
    depth_range: training
    sampler: {friction: 0.5, gripper_width_m: 0.08}
  models:
    - name: base
      title: Pre-trained GQCNN-2.0 (shipped base)
      model: {folder: ../models/gqcnn-2.0-base}
      crop_size: 96
    - name: finetuned
      title: Fine-tuned GQCNN (this step)
      model: finetuned
    # The question beside it: one network fine-tuned on every step's data together.
    - name: one
      title: Fine-tuned GQCNN (one for every step)
      model: assembly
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
