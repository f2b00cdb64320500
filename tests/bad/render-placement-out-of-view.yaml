# expect: 5:14: render.placement: the part at (0.42, -0.5), a corner of the placement region, is outside camera `train`'s 640 x 480 image (at pixel (-61, 179)):
include: ../../experiments/peg.yaml
# Half of it beyond the training camera's image.
render:
  placement: {x_range: [0.42, 0.58], y_range: [-0.5, 0.08]}
