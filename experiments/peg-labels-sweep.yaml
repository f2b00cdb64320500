# The paper's other proposal: labels from the robot check (feasibility: the pick grasp can be
# carried to the place pose without collision) against proximity to a sampled place grasp,
# times 20, 50 and 100 training frames. Both sets, 100 frames each (peg-100.yaml).
include: peg-100.yaml
sweep:
  grid:
    label.method: [proximity, feasibility]
    render.frames: [20, 50, 100]
