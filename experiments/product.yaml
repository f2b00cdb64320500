# docs/assemblies.md's tutorial: a product of your own from its CAD export, one mesh per part
# in the assembled frame and in mm (experiments/parts/product-export/, made by
# tests/product.rs): a plate with a hole onto the platform, a 10 mm square pin into the hole,
# a cap with a blind hole onto the pin's top. The cell, the cameras, the training and the
# evaluation are experiments/assembly.yaml's.
include: assembly.yaml
description: >-
  A plate, a pin and a cap from their CAD export, assembled in order on the platform.

assembly:
  # The included file's hand-written parts give way to the export.
  parts: []
  export:
    folder: parts/product-export
    unit: mm
    order: [plate, pin, cap]
    pick: {position: [0.5, 0.0], sampling: {runs: 3, grasps_per_run: 10, max_approach_angle_deg: 20}}
    place_sampling: {runs: 5, grasps_per_run: 40}
