# expect: 3:38: evaluate.dynamics.density_kg_m3: must be positive, got -1240
include: ../../experiments/peg.yaml
evaluate: {dynamics: {density_kg_m3: -1240}}
