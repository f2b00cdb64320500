# expect: 3:20: gripper.opening: impossible gripper opening 0.1 m: the Franka hand opens from 0 to 0.08 m
include: ../../experiments/peg.yaml
gripper: {opening: 0.1}
