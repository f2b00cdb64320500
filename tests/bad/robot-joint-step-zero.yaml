# expect: 3:29: robot.max_joint_step_rad: must be positive, got 0
include: ../../experiments/peg.yaml
robot: {max_joint_step_rad: 0}
