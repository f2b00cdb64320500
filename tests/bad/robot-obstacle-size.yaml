# expect: 5:28: robot.obstacles[0].size: `camera`: edge lengths must be positive, at most 100 m, got [0.18, -0.04, 0.04]
include: ../../experiments/peg.yaml
robot:
  obstacles:
    - {name: camera, size: [0.18, -0.04, 0.04], pose: {position: [0.5, 0.0, 0.72]}}
