# expect: 7:20: assembly.parts[0].relative_to: `peg` comes at or after `block` in the assembly order: a part is placed relative to the fixture or an earlier part
include: ../../experiments/assembly.yaml
assembly:
  parts:
    - name: block
      part: {mesh: {file: ../../experiments/parts/block.obj, unit: mm}}
      relative_to: peg
      pick: {sampling: {runs: 1, grasps_per_run: 2}}
      place_sampling: {runs: 1, grasps_per_run: 2}
    - name: peg
      part: {include: ../../experiments/parts/peg.yaml}
      pick: {sampling: {runs: 1, grasps_per_run: 2}}
      place_sampling: {runs: 1, grasps_per_run: 2}
