# expect: 3:21: robot.q7_samples: must be at least 1, got 0
include: ../../experiments/peg.yaml
robot: {q7_samples: 0}
