# The cnn_design machinery on two cells; with --profile smoke it runs in seconds.
include: cnn_design.yaml
name: smoke
description: The cnn_design suite cut to the constant baseline and ours_resnet18, for tests.
cells:
  - {id: constant, task: constant, seeds: 1}  # trains nothing: --seeds N leaves it at one
matrix:
  encoder: [ours_resnet18]
