# The training camera and the paper's proposed fix for Table 2: where the training frames are
# rendered from (the camera of Table 1 at 0.70 m, a higher one tilted the other way, and the
# evaluation's other camera itself) times camera randomisation in training off or on (wide
# enough, 0.15 m about the pose and 0.05 m on the target, to cover the other camera from the
# training one). Every variant is evaluated on both sets, 100 frames each (peg-100.yaml).
include: peg-100.yaml
cameras:
  high:
    intrinsics: primesense
    extrinsics: {look_at: {position: [0.40, -0.08, 0.80], target: [0.5, 0.0, 0.0]}}
sweep:
  grid:
    render.camera: [train, high, side]
    render.camera_jitter: [null, {position_m: 0.15, target_m: 0.05}]
