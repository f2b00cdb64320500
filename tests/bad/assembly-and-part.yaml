# expect: 4:3: part: beside `assembly`: an experiment is one part (`part`, `pick`, `place`) or an `assembly` of several, not both; `part` belongs to a part of `assembly.parts`
include: ../../experiments/assembly.yaml
part:
  include: ../../experiments/parts/peg.yaml
