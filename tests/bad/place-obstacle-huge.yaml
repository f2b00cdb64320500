# expect: 5:45: place.obstacles[0].size[2]: 1e308 is out of range: no setting takes a number beyond 1e6 in magnitude (lengths are in metres)
include: ../../experiments/peg.yaml
place:
  obstacles:
    - {name: block +x, size: [0.024, 0.012, 1e308], pose: {position: [0.518, 0.3, 0.135]}}
