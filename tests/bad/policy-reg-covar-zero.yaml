# expect: 3:20: evaluate.policy: gmm_reg_covar must be positive
include: ../../experiments/peg.yaml
evaluate: {policy: {gmm_reg_covar: 0}}
