# expect: 3:33: label.tolerance.position_m: must be positive, got -0.005
include: ../../experiments/peg.yaml
label: {tolerance: {position_m: -0.005}}
