# expect: 3:68: robot.motions.retreat: must not be negative, got -0.12
include: ../../experiments/peg.yaml
robot: {motions: {approach: 0.1, lift: 0.01, lower: 0.03, retreat: -0.12, step: 0.01}}
