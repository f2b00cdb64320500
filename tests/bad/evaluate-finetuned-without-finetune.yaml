# expect: 6:28: evaluate.models[0].model: model `tuned` is the fine-tuned network, but the experiment has no `finetune`; to stop b
include: ../../experiments/peg.yaml
finetune: null
evaluate:
  models:
    - {name: tuned, model: finetuned}
