# The peg experiment with evaluation sets large enough to separate the variants of a sweep:
# 100 frames of each camera. The sweeps (peg-crop-sweep, peg-camera-sweep, peg-labels-sweep)
# include it.
include: peg.yaml
evaluate:
  sets:
    - name: same-camera
      title: "Table 1: the training camera's extrinsics ({frames} frames)"
      camera: train
      frames: 100
      first_frame: 1000
      paper:
        base: {task: 0.65, pick: 1.0, place: 0.65}
        finetuned: {task: 0.9, pick: 1.0, place: 0.9}
    - name: other-camera
      title: "Table 2: a different camera ({frames} frames)"
      camera: side
      frames: 100
      first_frame: 2000
      paper:
        base: {task: 0.5, pick: 1.0, place: 0.5}
        finetuned: {task: 0.55, pick: 1.0, place: 0.55}
