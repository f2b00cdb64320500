# expect: 4:12: pick.resting: stable pose 40 does not exist: the part has 6 stable poses (0 to 5)
include: ../../experiments/peg.yaml
pick:
  resting: {stable: 40}
