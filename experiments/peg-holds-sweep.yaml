# Beyond the paper: the levers for fine-tuned grasps that hold the part, from the training
# camera and from the other one, each evaluated on 100 frames of each camera (peg-100.yaml)
# under both criteria.
# - build.depths: every labelled grasp again with the TCP 0, 3, 6, 9 and 12 mm under the
#   nearest surface on its jaw line, labelled valid only where the grasp serves the task and,
#   at that depth, the closed hand holds the part and is clear of the place scene: the dataset
#   then teaches depth.
# - evaluate.policy.depth_range: the search's TCP depths from the training grasps (on the peg
#   1.9-10.2 mm under the surface) instead of the 0-2 mm peg.yaml sets by hand.
# - evaluate.policy.approach: down the table's normal instead of along the tilted camera ray.
# The base model's rows change with the policy levers only.
include: peg-100.yaml
sweep:
  grid:
    build.depths: [null, {offsets_m: [0.0, 0.003, 0.006, 0.009, 0.012]}]
    evaluate.policy.depth_range: [sampler, training]
    evaluate.policy.approach: [camera_ray, table_normal]
