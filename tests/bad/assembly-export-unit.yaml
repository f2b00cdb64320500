# expect: 5:11: assembly.export.unit: must be lengths in metres within 100 m, got [0.0, 0.0, 105.0] (`plate`'s assembled pose is its mesh's coordinates read in m: is that the unit the CAD tool wrote?)
include: ../../experiments/product.yaml
assembly:
  export:
    unit: m
