# expect: 6:12: assembly.export.parts.cpa: `cpa` is no part of the order (did you mean `cap`?); the parts are: plate, pin, cap
include: ../../experiments/product.yaml
assembly:
  export:
    parts:
      cpa: {pick: {resting: {stable: 1}}}
