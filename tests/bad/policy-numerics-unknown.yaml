# expect: 3:31: evaluate.policy.numerics: unknown value `exakt`, expected one of `exact`, `fast`
include: ../../experiments/peg.yaml
evaluate: {policy: {numerics: exakt}}
