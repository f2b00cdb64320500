# expect: 7:17: cameras.side.extrinsics: the part at (0.42, -0.08), a corner of the placement region, is outside camera `side`'s 640 x 480 image (at pixel (1142
include: ../../experiments/peg.yaml
# The other camera aimed a metre beside the table's region.
cameras:
  side:
    intrinsics: primesense
    extrinsics: {look_at: {position: [1.5, 0.1, 0.68], target: [1.5, 0.0, 0.0]}}
