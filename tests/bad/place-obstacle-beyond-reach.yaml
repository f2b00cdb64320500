# expect: 5:30: place.obstacles[0].size: `platform`: edge lengths must be positive, at most 100 m, got [0.2, 0.2, 150.0]
include: ../../experiments/peg.yaml
place:
  obstacles:
    - {name: platform, size: [0.20, 0.20, 150], pose: {position: [0.5, 0.3, 0.05]}}
