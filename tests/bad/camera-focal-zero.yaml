# expect: 5:17: cameras.train.intrinsics: focal lengths must be positive, got fx = 0, fy = 525
include: ../../experiments/peg.yaml
cameras:
  train:
    intrinsics: {explicit: {fx: 0, fy: 525, cx: 319.5, cy: 239.5, width: 640, height: 480}}
