# expect: 4:11: evaluate.models: needs at least one entry
include: ../../experiments/peg.yaml
evaluate:
  models: []
