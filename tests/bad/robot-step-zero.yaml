# expect: 3:80: robot.motions.step: must be positive, got 0
include: ../../experiments/peg.yaml
robot: {motions: {approach: 0.1, lift: 0.01, lower: 0.03, retreat: 0.12, step: 0}}
