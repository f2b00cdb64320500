# expect: 3:32: label.tolerance.angle_deg: must be in (0, 180] degrees, got 0
include: ../../experiments/peg.yaml
label: {tolerance: {angle_deg: 0}}
