# expect: 3:29: build.depths.offsets_m: 0.06 m is beyond the hand's reach
include: ../../experiments/peg.yaml
build: {depths: {offsets_m: [0.0, 0.06]}}
