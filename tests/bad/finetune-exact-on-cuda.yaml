# expect: 3:28: finetune.train.device: cuda needs `numerics: fast`: exact numerics run on the CPU, since a GPU's sums are not a CPU's to the last bit
include: ../../experiments/peg.yaml
finetune: {train: {device: cuda}}
