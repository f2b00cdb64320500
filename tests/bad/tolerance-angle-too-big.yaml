# expect: 3:32: label.tolerance.angle_deg: must be in (0, 180] degrees, got 270
include: ../../experiments/peg.yaml
label: {tolerance: {angle_deg: 270}}
