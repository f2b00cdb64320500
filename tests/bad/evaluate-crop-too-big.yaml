# expect: 5:77: evaluate.models[0].crop_size: crop size 500 px must be between 32 and the image's smaller side (480 px) of camera `train`
include: ../../experiments/peg.yaml
evaluate:
  models:
    - {name: base, model: {folder: ../../models/gqcnn-2.0-base}, crop_size: 500}
