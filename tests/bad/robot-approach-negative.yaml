# expect: 3:29: robot.motions.approach: must be positive, got -0.1
include: ../../experiments/peg.yaml
robot: {motions: {approach: -0.1, lift: 0.01, lower: 0.03, retreat: 0.12, step: 0.01}}
