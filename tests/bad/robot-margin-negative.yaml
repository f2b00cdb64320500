# expect: 3:17: robot.margin: the safety margin must be zero or more metres, not -0.01
include: ../../experiments/peg.yaml
robot: {margin: -0.01}
