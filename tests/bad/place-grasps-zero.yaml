# expect: 3:36: place.sampling.grasps_per_run: must be at least 1, got 0
include: ../../experiments/peg.yaml
place: {sampling: {grasps_per_run: 0}}
