# Beyond the paper: the peg with the settings under which the fine-tuned network's grasps hold
# the part, from the training camera and from the other one (100 frames of each, as
# peg-100.yaml). peg.yaml stays the paper's setup.
# - evaluate.policy.approach: table_normal, the image grasp executed straight down the table's
#   normal, the jaw in the table plane: the holds sweep's one lever that cured the tilted
#   camera's table hits (peg-holds-sweep.yaml, docs/results/holds.md).
# - render.camera_jitter: the training frames from cameras moved about the training camera,
#   the camera sweep's lever that made the other camera's picked parts place
#   (peg-camera-sweep.yaml; docs/results/ablations.md, its heading "Training camera and camera
#   randomisation").
include: peg-100.yaml
render:
  camera_jitter: {position_m: 0.15, target_m: 0.05}
evaluate:
  policy:
    approach: table_normal
