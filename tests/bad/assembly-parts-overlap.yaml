# expect: 25:13: assembly.parts[2].pose: scene `place`: the part overlaps `peg` in its pose here; move the part or the obstacle
include: ../../experiments/assembly.yaml
assembly:
  parts:
    - name: block
      part: {mesh: {file: ../../experiments/parts/block.obj, unit: mm}}
      pose: {position: [0, 0, 0.135]}
      pick: {sampling: {runs: 1, grasps_per_run: 2}}
      place_sampling: {runs: 1, grasps_per_run: 2}
    - name: peg
      part: {include: ../../experiments/parts/peg.yaml}
      relative_to: block
      pose: {position: [0, 0, 0.015], rpy_deg: [0, -90, 0]}
      pick: {sampling: {runs: 1, grasps_per_run: 2}}
      place_sampling: {runs: 1, grasps_per_run: 2}
    # Its hole 18 mm wide, the peg's thick part 20 mm.
    - name: collar
      part:
        parts:
          - shape: {box: {size: [0.040, 0.011, 0.010]}}
            pose: {position: [0, 0.0145, 0]}
          - shape: {box: {size: [0.040, 0.011, 0.010]}}
            pose: {position: [0, -0.0145, 0]}
      relative_to: block
      pose: {position: [0, 0, 0.040]}
      pick: {sampling: {runs: 1, grasps_per_run: 2}}
      place_sampling: {runs: 1, grasps_per_run: 2}
