# expect: 3:23: build.val_fraction: must be between 0 and 1 (both sides of the split need frames), got 0
include: ../../experiments/peg.yaml
build: {val_fraction: 0}
