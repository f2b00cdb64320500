# expect: 5:14: place.part_pose: the part touches nothing in its place pose: the nearest obstacle, `block +y`, is 30.0 mm away, so the part would fall when the 
include: ../../experiments/peg.yaml
# 10 cm above the fixture.
place:
  part_pose: {position: [0.5, 0.3, 0.25], rpy_deg: [0, -90, 0]}
