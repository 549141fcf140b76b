# The paper's encoder comparison (Tab. cnn_design): trained on LSD, RL on the LSD test set.
name: cnn_design
description: >-
  Encoder designs (single / siamese / ours fusion of VGG16, GoogLeNet, ResNet18) trained on
  LSD image pairs of the tabletop scene and evaluated on a held-out LSD test set, beside the
  constant predictor (the training set's mean label).
version: 1
primary_metric: rl
paper_source: Raj et al. 2020, Tab. cnn_design (RL on the test set, parameter counts)

datasets:
  train: {scene: tabletop, preset: lsd, role: train, seed: 0}
  val: {scene: tabletop, preset: lsd, role: val, seed: 1}
  test: {scene: tabletop, preset: lsd, role: test, seed: 2}

# Every row trains on the same pairs with the same schedule (the profile's), so that the rows
# compare; the train-samples column shows it. VGG16 trains ~5x slower than the others on a CPU
# and takes most of the suite's time.
cells:
  - {id: constant, task: constant, seeds: 1}  # trains nothing: --seeds N leaves it at one
  - {id: single_vgg16, encoder: single_vgg16}
  - {id: siamese_vgg16, encoder: siamese_vgg16}
  - {id: ours_vgg16, encoder: ours_vgg16}
  - {id: single_googlenet, encoder: single_googlenet}
  - {id: siamese_googlenet, encoder: siamese_googlenet}
  - {id: ours_googlenet, encoder: ours_googlenet}
  - {id: single_resnet18, encoder: single_resnet18}
  - {id: siamese_resnet18, encoder: siamese_resnet18}
  - {id: ours_resnet18, encoder: ours_resnet18}
  - {id: ours_resnet18_eq2, encoder: ours_resnet18, loss: auto}  # Eq. 2, learned balance

metrics:
  rl: {label: RL, direction: down, format: .6f}
  # RL again with every test pair's reference image taken from another pair (labels kept):
  # higher means the design reads I*; near RL, it ignores I* (the constant row's equals its RL).
  rl_shuffled: {label: RL shuffled I*, direction: up, format: .6f, short: shuffled I*}
  median_t: {label: median t error, direction: down, format: .2f, scale: 100, unit: cm, group: median error, short: t}
  median_r: {label: median θu error, direction: down, format: .3f, unit: rad, group: median error, short: θu}
  params: {label: params, direction: down, format: .2f, scale: 1.0e-6, unit: M}
  train_samples: {label: train samples, direction: up, format: .0f}
  train_time: {label: train time, direction: down, format: .0f, unit: s}
  inference_ms: {label: inference, direction: down, format: .2f, unit: ms/pair}

columns: [rl, rl_shuffled, median_t, median_r, params, train_samples, train_time, inference_ms]
# The LaTeX table a paper inputs fits one column of a two-column page; the training costs come
# with `vsbench leaderboard publish cnn_design --latex-columns all`. Its cells show means only:
# one test set gives no spread, and RL's `[low, high]` intervals would not fit (the Markdown,
# HTML and CSV show them).
latex_columns: [rl, rl_shuffled, median_t, median_r, params]
latex_spread: false

paper:
  single_vgg16: {rl: 0.000634, params: 134.3e6}
  siamese_vgg16: {rl: 0.000906, params: 134.5e6}
  ours_vgg16: {rl: 0.000606, params: 136.4e6}
  siamese_googlenet: {rl: 0.003394, params: 7.29e6}
  ours_googlenet: {rl: 0.002242, params: 7.12e6}
  single_resnet18: {rl: 0.001247, params: 10.4e6}
  siamese_resnet18: {rl: 0.001435, params: 14.4e6}
  ours_resnet18: {rl: 0.000665, params: 10.5e6}
  ours_resnet18_eq2: {rl: 0.000782, params: 10.5e6}
