# What each of vsbench's changes to the paper's recipe buys in closed loop: lsd_only as the
# paper's text describes it (row paper), then each row adds one change to the row above it.
# Every row servos 100 proximal episodes in the paper's setting, a fixed goal (randomization
# goal: false), its starts drawn uniformly within the proximal limits.
name: servo_recipe
description: >-
  lsd_only (ours_resnet18) servoing from proximal start offsets to a fixed goal, from the
  paper's recipe (Eq. 1 loss, pairs as rendered, no run-time corrections) with vsbench's
  changes added one at a time: bias calibration, the symmetric estimate, swapped and zero pairs,
  a longer schedule, and last the reference code's MSE loss (the vsbench recipe).
# 2: uniform starts and each scenario's own episodes (version 1 drew the datasets' mixture).
version: 2
primary_metric: proximal_pe
paper_source: Raj et al. 2020, Tab. switch2, row LSD only (100 simulated episodes)

datasets:
  lsd: {scene: tabletop, preset: lsd, role: train, seed: 0, randomization: {goal: false}}

cells:
  - id: paper
    task: servo
    encoder: ours_resnet18
    recipe: paper
    train: lsd
    val: null
    test: null
    params: &servo {method: lsd_only, scenarios: [proximal]}
    profile_params: &episodes {quick: {episodes: 100}}
  - id: bias_calibration
    task: servo
    encoder: ours_resnet18
    recipe: paper
    train: lsd
    val: null
    test: null
    params: {<<: *servo, options: {calibrate_bias: true}}
    profile_params: *episodes
  - id: symmetric_estimate
    task: servo
    encoder: ours_resnet18
    recipe: paper
    train: lsd
    val: null
    test: null
    params: {<<: *servo, options: &corrections {calibrate_bias: true, symmetric: true}}
    profile_params: *episodes
  - id: swapped_pairs
    task: servo
    encoder: ours_resnet18
    recipe: paper
    train: lsd
    val: null
    test: null
    params:
      <<: *servo
      options: *corrections
      fit: {swap_fraction: 0.4, zero_fraction: 0.1}
    profile_params: *episodes
  - id: longer_schedule
    task: servo
    encoder: ours_resnet18
    recipe: paper
    train: lsd
    val: null
    test: null
    params:
      <<: *servo
      options: *corrections
      fit: {swap_fraction: 0.4, zero_fraction: 0.1}
    # The switching suite's LSD regressor: 4 epochs (then the profile's fine-tune epoch) where the
    # profile gives 1.
    profile_params: {quick: {episodes: 100, fit: {swap_fraction: 0.4, zero_fraction: 0.1, epochs: 4}}}
  - id: vsbench
    task: servo
    encoder: ours_resnet18
    recipe: vsbench
    train: lsd
    val: null
    test: null
    params: *servo
    profile_params: {quick: {episodes: 100, fit: {epochs: 4}}}

metrics:
  proximal_pe: {label: proximal PE, direction: down, format: .3f, unit: m, group: proximal, short: PE}
  proximal_re: {label: proximal RE, direction: down, format: .3f, unit: rad, group: proximal, short: RE}
  proximal_pe_median: {label: proximal median PE, direction: down, format: .3f, unit: m, group: proximal, short: median PE}
  proximal_converged: {label: proximal converged, direction: up, format: .0f, scale: 100, unit: "%", group: proximal, short: converged}
  proximal_closer: {label: proximal ended closer, direction: up, format: .0f, scale: 100, unit: "%", group: proximal, short: ended closer}

columns: [proximal_pe, proximal_re, proximal_pe_median, proximal_converged, proximal_closer]
# The LaTeX table fits one column of a two-column page; the rest come with --latex-columns all.
latex_columns: [proximal_pe, proximal_re, proximal_converged]

paper:
  paper: {proximal_pe: 0.042, proximal_re: 0.083}
