# expect: 3:20: build.crop_size: crop size 16 px must be between 32 and the image's smaller side (480 px) of camera `train`
include: ../../experiments/peg.yaml
build: {crop_size: 16}
