# expect: 3:37: evaluate.dynamics.grip_force_n: must be in (0, 70] N, the Franka hand's continuous grasping force, got 140
include: ../../experiments/peg.yaml
evaluate: {dynamics: {grip_force_n: 140}}
