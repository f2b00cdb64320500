# expect: 4:16: place.relative_to: `platfrom` is not an obstacle of `place.obstacles` (did you mean `platform`?); there are: platform, block +y, block -y, block
include: ../../experiments/peg.yaml
place:
  relative_to: platfrom
