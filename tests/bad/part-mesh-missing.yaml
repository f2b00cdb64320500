# expect: 3:21: part.mesh.file: cannot read the mesh 
include: ../../experiments/peg.yaml
part: {mesh: {file: no-such-part.stl, unit: mm}}
