# The paper's peg: a thin box 0.10 x 0.01 x 0.01 m at the origin and a thick box
# 0.03 x 0.02 x 0.02 m around its end at x = 0.035 (they overlap; mass properties count the
# union once). Included by the experiments that use the peg.
parts:
  - shape: {box: {size: [0.10, 0.01, 0.01]}}
  - shape: {box: {size: [0.03, 0.02, 0.02]}}
    pose: {position: [0.035, 0, 0]}
