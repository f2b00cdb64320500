# expect: 4:14: non-finite float `.nan` rejected
include: ../../experiments/peg.yaml
pick:
  position: [.nan, 0.0]
