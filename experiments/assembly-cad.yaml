# experiments/assembly.yaml's three parts read from their CAD export instead of written by hand:
# one mesh per part in experiments/parts/assembly-export/, each in the assembly's frame and in
# mm, as CAD tools and assembly datasets export them. Each part's shape, its assembled pose (the
# file's own coordinates) and its resting poses on the table (from the mesh) come from the
# files; the order and the unit from here. Everything else (the cell, the cameras, the training
# and the evaluation) is experiments/assembly.yaml's.
include: assembly.yaml
description: >-
  A block, a peg and a collar from their CAD export, assembled in order: per step sample, label,
  render, build, fine-tune and evaluate, each place scene holding the fixture and the earlier
  parts.

assembly:
  # The included file's hand-written parts give way to the export.
  parts: []
  export:
    folder: parts/assembly-export
    unit: mm
    order: [block, peg, collar]
    pick: {position: [0.5, 0.0], sampling: {runs: 3, grasps_per_run: 10, max_approach_angle_deg: 20}}
    place_sampling: {runs: 5, grasps_per_run: 40}
    # Standing, as the hand-written file presents it (the same face down: `orchestrate poses`).
    parts:
      block: {pick: {resting: {stable: 4}}}

# The export's parts lie on the table in their meshes' most probable stable pose, the same faces
# down as the hand-written file's, but at another yaw (an object frame's convention): the peg
# lies the other way round, its thick end towards the Panda, and the robot check
# (assembly.yaml's `feasibility`) finds no pick grasp of it that the arm can also place thin
# end down. Its grasps are labelled as the paper labels them, by a matching place grasp.
label: {method: proximity}
