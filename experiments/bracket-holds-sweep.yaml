# The levers for grasps that hold (peg-holds-sweep.yaml) on a second part, the L-bracket
# (bracket.yaml, 100 frames of each camera), in lockstep rather than as a grid: the paper's
# settings; the two policy levers (the search's depths from the training grasps, the approach
# down the table's normal); and these with the depth datapoints added to the dataset.
include: bracket.yaml
sweep:
  zip:
    build.depths: [null, null, {offsets_m: [0.0, 0.003, 0.006, 0.009, 0.012]}]
    evaluate.policy.depth_range: [sampler, training, training]
    evaluate.policy.approach: [camera_ray, table_normal, table_normal]
