# expect: 3:36: evaluate.policy.gmm_reg_covar: must be positive, got 0
include: ../../experiments/peg.yaml
evaluate: {policy: {gmm_reg_covar: 0}}
