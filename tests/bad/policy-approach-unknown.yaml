# expect: 3:31: evaluate.policy.approach: unknown value `table_normall`, expected one of `optical_axis`, `camera_ray`, `table_normal`
include: ../../experiments/peg.yaml
evaluate: {policy: {approach: table_normall}}
