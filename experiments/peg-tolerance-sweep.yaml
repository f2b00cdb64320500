# An ablation over the correspondence angle: three variants of the peg experiment that differ
# only in the label stage, so the two sample stages are shared and run once.
include: peg.yaml
sweep:
  grid:
    label.tolerance.angle_deg: [5, 10, 15]
