# expect: 6:15: evaluate.sets[0].title: `{frame}` is not known here; a title may hold `{frames}` (the set's frame count) and `{part}` (the part's name)
include: ../../experiments/peg.yaml
evaluate:
  sets:
    - {name: same, camera: train, frames: 2, first_frame: 1000,
       title: "The training camera ({frame} frames)"}
