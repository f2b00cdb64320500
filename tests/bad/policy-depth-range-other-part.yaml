# expect: 11:48: evaluate.policy.sampler.depth_offsets_m: [0.0, 0.002] puts the TCP 0.0 to 2.0 mm under the part's top, where no grasp straight down onto the part as it lies holds it
include: ../../experiments/peg.yaml
# The peg made round: a pin 9 mm across with a 20 mm head, whose sides face up under its top
# (the paper's boxes are vertical there), so the range written for the boxes holds nothing.
part:
  parts:
    - shape: {cylinder: {radius: 0.0045, height: 0.10}}
      pose: {rpy_deg: [0, 90, 0]}
    - shape: {cylinder: {radius: 0.01, height: 0.03}}
      pose: {position: [0.035, 0, 0], rpy_deg: [0, 90, 0]}
evaluate: {policy: {sampler: {depth_offsets_m: [0.0, 0.002]}}}
