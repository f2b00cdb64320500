# expect: 3:25: pick.sampling.runs: must be at least 1, got 0
include: ../../experiments/peg.yaml
pick: {sampling: {runs: 0}}
