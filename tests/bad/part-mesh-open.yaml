# expect: 3:21: part.mesh.file: mesh tests/bad/open-box.stl: not closed: 4 edges belong to one triangle only (one at vertex (0, 0, 0) mm)
include: ../../experiments/peg.yaml
part: {mesh: {file: open-box.stl, unit: mm}}
# open-box.stl is two triangles of a 10 mm square: not closed, and the error says so in mm.
