# expect: 3:43: pick.sampling.max_approach_angle_deg: must be in (0, 90] degrees from straight down, got 120
include: ../../experiments/peg.yaml
pick: {sampling: {max_approach_angle_deg: 120}}
