# expect: 6:26: evaluate.models[1].model: model `one` is one network for an assembly's steps, but the experiment is one part (no `assembly`); use `finetuned`
include: ../../experiments/peg.yaml
evaluate:
  models:
    - {name: base, model: {folder: ../../models/gqcnn-2.0-base}, crop_size: 96}
    - {name: one, model: assembly}
