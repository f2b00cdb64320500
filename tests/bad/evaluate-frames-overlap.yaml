# expect: 5:56: evaluate.sets[0].first_frame: frames 10..15 overlap the training frames 0..20; frames are seeded by index, so set `first_frame` to 20 or more
include: ../../experiments/peg.yaml
evaluate:
  sets:
    - {name: a, camera: train, frames: 5, first_frame: 10}
