# expect: 6:68: assembly.parts[0].part.mesh.unit: the mesh is 70.0000 m across read in `m`, no part a hand picks: is its unit `mm`?
include: ../../experiments/assembly.yaml
assembly:
  parts:
    - name: block
      part: {mesh: {file: ../../experiments/parts/block.obj, unit: m}}
      pose: {position: [0, 0, 0.135]}
      pick: {sampling: {runs: 1, grasps_per_run: 2}}
      place_sampling: {runs: 1, grasps_per_run: 2}
