# The paper's switching strategies (Tab. switch2), its six rows, beside the oracle: each
# method trains with its own recipe on the tabletop scene, then servos from proximal and
# distal start offsets drawn uniformly within their limits (100 episodes on `quick` and
# `paper`; the steps from the profile), and from the proximal episodes again, perturbed: the
# reference under other light with the distractors elsewhere, and mid-episode a lighting
# change, an occluder and blur (docs/servo.md, "The perturbed scenario").
name: switching
description: >-
  Switching strategies for pose-based visual servoing: one CNN on LSD, one on LSD+SSD, an
  LSD→SSD switch on the photometric error, a CNN classifier that picks the regressor, one
  CNN with an auxiliary domain head, and one CNN with three heads trained with MAML; final
  position and rotation errors after servoing from proximal and distal start offsets, beside
  the oracle (the true pose) as the baseline.
# 2: meta_switch; 100 quick episodes; uniform starts, each scenario its own episodes.
# 3: the classical rows (dvs, pbvs_features, cnn_dvs) on the same episodes; failed and lost.
# 4: the perturbed scenario (the proximal episodes in tabletop_perturbed) for every row.
version: 4
primary_metric: proximal_pe
# Beside the converged share by vsbench's rule (PE < 1 cm and RE < 1°), the shares by CNS's
# (PE < 10 % of the camera's distance, RE < 10°) and by ViT-VS's (both errors down by 90 %).
success_rules: [vsbench, cns, vitvs]
paper_source: Raj et al. 2020, Tab. switch2 (100 simulated episodes; PE/RE mean, in m/rad)

datasets:
  # The LSD training set of every method; servo cells score in closed loop, on no test set.
  lsd: {scene: tabletop, preset: lsd, role: train, seed: 0}

cells:
  - id: oracle
    task: servo
    seeds: 1  # trains nothing: --seeds N leaves it at one
    train: lsd
    val: null
    test: null
    params: {method: oracle, scenarios: [proximal, distal, perturbed]}
    profile_params: {quick: {episodes: 100}}  # the paper's count (the profile gives 20)
  - id: lsd_only
    task: servo
    encoder: ours_resnet18
    train: lsd
    val: null
    test: null
    params: {method: lsd_only, scenarios: [proximal, distal, perturbed]}
    # 2 epochs learned the pose offline but servoed to a median 3 cm; the LSD regressor (shared
    # by lsd_only and both switches) gets 4 (docs/servo.md, measured on tabletop v1), then the
    # quick profile's fine-tune epoch at lr 1e-5 (added after the published run).
    profile_params: {quick: {episodes: 100, fit: {epochs: 4}}}
  - id: comb
    task: servo
    encoder: ours_resnet18
    train: lsd
    val: null
    test: null
    # The methods that also learn from small-scale displacements (SSD) share these params.
    params: &switching
      method: comb
      data:
        ssd: {scene: tabletop, preset: ssd, seed: 1}
      scenarios: [proximal, distal, perturbed]
    # On the quick profile the networks that learn from LSD + SSD see as many samples as the
    # LSD regressor (2 epochs of 24,000 pairs against 4 of 12,000); the SSD regressor of the
    # switches, fine-tuned from the LSD one, and cnn_switch's classifier get one epoch.
    profile_params: {quick: {episodes: 100, fit: {epochs: 2}}}
  - id: vanilla_switch
    task: servo
    encoder: ours_resnet18
    train: lsd
    val: null
    test: null
    params: {<<: *switching, method: vanilla_switch}
    profile_params: {quick: {episodes: 100, fit: {epochs: 4, ssd_epochs: 1}}}
  - id: cnn_switch
    task: servo
    encoder: ours_resnet18
    train: lsd
    val: null
    test: null
    params: {<<: *switching, method: cnn_switch}
    profile_params:
      quick:
        episodes: 100
        fit: {epochs: 4, ssd_epochs: 1, classifier_epochs: 1, classifier_pairs: 6000}
  - id: implicit_switch
    task: servo
    encoder: ours_resnet18
    train: lsd
    val: null
    test: null
    params: {<<: *switching, method: implicit_switch}
    profile_params: {quick: {episodes: 100, fit: {epochs: 2}}}
  - id: meta_switch
    task: servo
    encoder: ours_resnet18
    train: lsd
    val: null
    test: null
    params: {<<: *switching, method: meta_switch}
    # From random init, 2 epochs of meta steps (376) learnt no more than the mean pose and a
    # chance classifier (docs/servo.md): on the quick profile meta-training starts from the LSD
    # regressor of lsd_only and the switches (4 epochs, trained once for all three), then runs
    # 2 epochs of meta steps over the smallest task's support half, as comb and
    # implicit_switch see LSD + SSD for 2 epochs; then each head's fine-tuning for the
    # profile's fine-tune epoch.
    profile_params: {quick: {episodes: 100, fit: {epochs: 2, warm_start_epochs: 4}}}

  # Classical servoing on the same seeded episodes (plugins/vsbench_classical): photometric
  # visual servoing, PBVS from ORB matches and PnP, and lsd_only's network far from the goal
  # with DVS near it. They render the reference's depth; dvs and pbvs_features train nothing.
  - id: dvs
    task: servo
    seeds: 1  # trains nothing: --seeds N leaves it at one
    train: lsd
    val: null
    test: null
    params: {method: dvs, scenarios: [proximal, distal, perturbed]}
    profile_params: {quick: {episodes: 100}}
  - id: pbvs_features
    task: servo
    seeds: 1  # trains nothing: --seeds N leaves it at one
    train: lsd
    val: null
    test: null
    params: {method: pbvs_features, scenarios: [proximal, distal, perturbed]}
    profile_params: {quick: {episodes: 100}}
  # Features at 64² are far less accurate than at 224² (docs/classical.md): the same
  # episodes rendered at 224² too.
  - id: pbvs_features_224
    task: servo
    seeds: 1  # trains nothing: --seeds N leaves it at one
    train: lsd
    val: null
    test: null
    params: {method: pbvs_features, scenarios: [proximal, distal, perturbed], size: 224}
    profile_params: {quick: {episodes: 100}}
  - id: cnn_dvs
    task: servo
    encoder: ours_resnet18
    train: lsd
    val: null
    test: null
    params: {method: cnn_dvs, scenarios: [proximal, distal, perturbed]}
    # lsd_only's fit settings: the same LSD regressor, trained once for both.
    profile_params: {quick: {episodes: 100, fit: {epochs: 4}}}
  # DVS's final error at 64² stops at 2–3 mm (a pixel spans about 3 cm of table): the same
  # network and episodes rendered at 128², DVS servoing on them, the CNN seeing them at 64²
  # (docs/classical.md).
  - id: cnn_dvs_128
    task: servo
    encoder: ours_resnet18
    train: lsd
    val: null
    test: null
    params:
      method: cnn_dvs
      scenarios: [proximal, distal, perturbed]
      options: {render_size: 128}
    profile_params: {quick: {episodes: 100, fit: {epochs: 4}}}

metrics:
  # MiB (2^20 bytes) of the saved weights (the key keeps version 1's name, which published
  # boards use); the paper's sizes below are its "MB".
  size_mb: {label: model size, direction: down, format: .2f, unit: MiB, short: size}
  proximal_pe: {label: proximal PE, direction: down, format: .3f, unit: m, group: proximal, short: PE}
  proximal_re: {label: proximal RE, direction: down, format: .3f, unit: rad, group: proximal, short: RE}
  proximal_converged: {label: proximal converged, direction: up, format: .0f, scale: 100, unit: "%", group: proximal, short: converged}
  proximal_pe_median: {label: proximal median PE, direction: down, format: .3f, unit: m, group: proximal, short: median PE}
  proximal_closer: {label: proximal ended closer, direction: up, format: .0f, scale: 100, unit: "%", group: proximal, short: ended closer}
  distal_pe: {label: distal PE, direction: down, format: .3f, unit: m, group: distal, short: PE}
  distal_re: {label: distal RE, direction: down, format: .3f, unit: rad, group: distal, short: RE}
  distal_converged: {label: distal converged, direction: up, format: .0f, scale: 100, unit: "%", group: distal, short: converged}
  distal_pe_median: {label: distal median PE, direction: down, format: .3f, unit: m, group: distal, short: median PE}
  distal_closer: {label: distal ended closer, direction: up, format: .0f, scale: 100, unit: "%", group: distal, short: ended closer}
  perturbed_pe: {label: perturbed PE, direction: down, format: .3f, unit: m, group: perturbed, short: PE}
  perturbed_re: {label: perturbed RE, direction: down, format: .3f, unit: rad, group: perturbed, short: RE}
  perturbed_converged: {label: perturbed converged, direction: up, format: .0f, scale: 100, unit: "%", group: perturbed, short: converged}
  perturbed_pe_median: {label: perturbed median PE, direction: down, format: .3f, unit: m, group: perturbed, short: median PE}
  perturbed_closer: {label: perturbed ended closer, direction: up, format: .0f, scale: 100, unit: "%", group: perturbed, short: ended closer}
  # A classical row's failed and lost shares (zero for the learned rows): in every result and
  # the published JSON, not in the tables, which are as wide as a page allows.
  proximal_failed: {label: proximal failed, direction: down, format: .0f, scale: 100, unit: "%", group: proximal, short: failed}
  proximal_lost: {label: proximal steps lost, direction: down, format: .0f, scale: 100, unit: "%", group: proximal, short: lost}
  distal_failed: {label: distal failed, direction: down, format: .0f, scale: 100, unit: "%", group: distal, short: failed}
  distal_lost: {label: distal steps lost, direction: down, format: .0f, scale: 100, unit: "%", group: distal, short: lost}
  perturbed_failed: {label: perturbed failed, direction: down, format: .0f, scale: 100, unit: "%", group: perturbed, short: failed}
  perturbed_lost: {label: perturbed steps lost, direction: down, format: .0f, scale: 100, unit: "%", group: perturbed, short: lost}

columns:
  - size_mb
  - proximal_pe
  - proximal_re
  - proximal_converged
  - proximal_pe_median
  - proximal_closer
  - distal_pe
  - distal_re
  - distal_converged
  - distal_pe_median
  - distal_closer
  - perturbed_pe
  - perturbed_converged
  - perturbed_pe_median
# The LaTeX table a paper inputs, like the paper's own: PE and RE means under proximal and
# distal, beside the model size. Four `mean ± std` columns do not fit one column of a
# two-column page, so it shows means (the other formats keep the spreads); every column comes
# with `vsbench leaderboard publish switching --latex-columns all`.
latex_columns: [size_mb, proximal_pe, proximal_re, distal_pe, distal_re]
latex_spread: false

paper:
  lsd_only: {size_mb: 64.65, proximal_pe: 0.042, proximal_re: 0.083, distal_pe: 0.079, distal_re: 0.121}
  comb: {size_mb: 64.65, proximal_pe: 0.024, proximal_re: 0.040, distal_pe: 0.088, distal_re: 0.121}
  vanilla_switch: {size_mb: 129.30, proximal_pe: 0.039, proximal_re: 0.073, distal_pe: 0.130, distal_re: 0.154}
  cnn_switch: {size_mb: 177.46, proximal_pe: 0.023, proximal_re: 0.039, distal_pe: 0.031, distal_re: 0.053}
  implicit_switch: {size_mb: 64.66, proximal_pe: 0.026, proximal_re: 0.044, distal_pe: 0.023, distal_re: 0.042}
  meta_switch: {size_mb: 81.16, proximal_pe: 0.021, proximal_re: 0.035, distal_pe: 0.023, distal_re: 0.038}
