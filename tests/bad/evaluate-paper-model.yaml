# expect: 5:80: evaluate.sets[0].paper.finetund: `finetund` is not a model of `evaluate.models` (did you mean `finetuned`?)
include: ../../experiments/peg.yaml
evaluate:
  sets:
    - {name: a, camera: train, frames: 5, first_frame: 1000, paper: {finetund: {task: 0.9, pick: 1, place: 0.9}}}
