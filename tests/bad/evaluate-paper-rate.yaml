# expect: 5:83: evaluate.sets[0].paper.base.task: must be between 0 and 1, got 65
include: ../../experiments/peg.yaml
evaluate:
  sets:
    - {name: a, camera: train, frames: 5, first_frame: 1000, paper: {base: {task: 65, pick: 1, place: 0.65}}}
