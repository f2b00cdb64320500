# An L-bracket: a 80 x 30 x 6 mm foot and a 50 mm upright leg of the same width and
# thickness standing on its +x end, so the part is 56 mm tall where the peg is 10 to 20 mm.
# Included by the experiments that use the bracket.
parts:
  - shape: {box: {size: [0.080, 0.030, 0.006]}}
  - shape: {box: {size: [0.006, 0.030, 0.050]}}
    pose: {position: [0.037, 0, 0.028]}
