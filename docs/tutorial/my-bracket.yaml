# The tutorial's part (README, "Your own part"): an L-bracket from an STL file in millimetres,
# set into the nest of experiments/bracket.yaml, whose task, robot, cameras and training it
# takes. The mesh replaces that file's primitives: an including file's `part` wins.
include: ../../experiments/bracket.yaml
part:
  mesh: {file: bracket.stl, unit: mm}
