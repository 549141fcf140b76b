# The paper's domain-randomization ablation (Tab. ablation) on a simulated arm: lsd_only
# (ours_resnet18, the vsbench recipe) trained on tabletop LSD pairs rendered with all factors
# on, or with one of texture, distractors or lighting off; each fine-tuned on the same 100
# pairs collected through the UR10e (only its pose head, as the paper fine-tuned its FC layers
# on 100 real pairs), then servoed on the arm from the paper's real-world start offsets, the
# arm's world fully randomized (as the real world is unseen).
name: dr_ablation
description: >-
  Domain randomization ablated: lsd_only trained on tabletop pairs with every randomization
  factor on, or with texture, distractors or lighting fixed; its pose head fine-tuned on 100
  pairs from the UR10e arm scene; final position and rotation errors after servoing the arm
  from the paper's real-world start offsets (50 episodes on quick, the paper's 10 elsewhere).
# 2: the fine-tune starts with a learning-rate warm-up; cnn_dvs beside `full` on the arm.
version: 2
primary_metric: real_pe
paper_source: Raj et al. 2020, Tab. ablation (10 real-world episodes on a UR10; PE/RE mean ± std, in m/rad)

datasets:
  lsd: {scene: tabletop, preset: lsd, role: train, seed: 0}
  lsd_no_texture: {scene: tabletop, preset: lsd, role: train, seed: 0, randomization: {texture: false}}
  lsd_no_distractors: {scene: tabletop, preset: lsd, role: train, seed: 0, randomization: {distractors: false}}
  lsd_no_lighting: {scene: tabletop, preset: lsd, role: train, seed: 0, randomization: {lighting: false}}

cells:
  - id: full
    task: servo
    encoder: ours_resnet18
    train: lsd
    val: null
    test: null
    params: &arm
      method: lsd_only
      scenarios: [real]
      episodes: 10
      # The same 100 arm pairs for every variant (seed 1: not the servo episodes' offsets).
      transfer: {scene: ur10e, preset: real, n: 100, seed: 1}
    # 10 episodes cannot tell the variants apart (the paper's std is up to 0.8× its mean).
    profile_params: &episodes {quick: {episodes: 50}}
  - id: no_texture
    task: servo
    encoder: ours_resnet18
    train: lsd_no_texture
    val: null
    test: null
    params: *arm
    profile_params: *episodes
  - id: no_distractors
    task: servo
    encoder: ours_resnet18
    train: lsd_no_distractors
    val: null
    test: null
    params: *arm
    profile_params: *episodes
  - id: no_lighting
    task: servo
    encoder: ours_resnet18
    train: lsd_no_lighting
    val: null
    test: null
    params: *arm
    profile_params: *episodes
  # `full`'s network (the same shared training and the same fine-tune on the arm's 100
  # pairs) far from the goal, photometric visual servoing near it (plugins/vsbench_classical).
  - id: full_cnn_dvs
    task: servo
    encoder: ours_resnet18
    train: lsd
    val: null
    test: null
    params: {<<: *arm, method: cnn_dvs}
    profile_params: *episodes

metrics:
  real_pe: {label: real-world PE, direction: down, format: .3f, unit: m, group: real, short: PE}
  real_re: {label: real-world RE, direction: down, format: .3f, unit: rad, group: real, short: RE}
  real_pe_median: {label: real-world median PE, direction: down, format: .3f, unit: m, group: real, short: median PE}
  real_converged: {label: real-world converged, direction: up, format: .0f, scale: 100, unit: "%", group: real, short: converged}
  real_blocked: {label: blocked by the arm, direction: down, format: .0f, scale: 100, unit: "%", group: real, short: blocked}

columns: [real_pe, real_re, real_pe_median, real_converged, real_blocked]
latex_columns: [real_pe, real_re]

paper:
  full: {real_pe: 0.011, real_re: 0.051}
  no_texture: {real_pe: 0.044, real_re: 0.484}
  no_distractors: {real_pe: 0.035, real_re: 0.118}
  no_lighting: {real_pe: 0.018, real_re: 0.107}
