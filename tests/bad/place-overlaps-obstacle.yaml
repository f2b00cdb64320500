# expect: 5:14: place.part_pose: scene `place`: the part overlaps `platform` in its pose here; move the part or the obstacle
include: ../../experiments/peg.yaml
# 1 mm into the platform.
place:
  part_pose: {position: [0.5, 0.3, 0.149], rpy_deg: [0, -90, 0]}
