# expect: 5:14: executor.resources.finetun: no stage kind is called `finetun` (did you mean `finetune`?)
include: ../../experiments/peg.yaml
executor:
  resources:
    finetun: {time: "2:00:00"}
