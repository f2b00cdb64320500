# expect: 6:39: evaluate.sets[1].frames: must be at least 1, got 0
include: ../../experiments/peg.yaml
evaluate:
  sets:
    - {name: a, camera: train, frames: 5, first_frame: 1000}
    - {name: b, camera: side, frames: 0, first_frame: 2000}
