# paper: the protocol of Ziegler et al. (L4DC 2025). All evaluation datasets, 2 % / 10 % / 100 %
# of the training pool (20,000 trajectories for the simulated cart-poles) plus 0 % for zero-shot
# models, 20 repeats (repeat r = training subset r of the manifest and seed r), c = 32, m = 32.
# The models train to their own defaults (baselines/<name>/config.yaml). A GPU job: pass
# `--device cuda` to `dynfm bench run` (the device is not part of the protocol's hash).
name: paper
description: the paper's protocol, 20 repeats at 2 / 10 / 100 % (+ 0 % zero-shot); a GPU job
c: 32
m: 32
fractions: [0.02, 0.1, 1.0]
repeats: 20
zero_shot_repeats: 1        # a zero-shot model is deterministic on a fixed test set
seed: 0
batch_size: 2048
example_window: 0
timeouts: {fit_s: 7200, predict_s: 1800}
datasets:
  - {id: cartpole-fixed-zero@v1}
  - {id: cartpole-random-pink@v1}
  - {id: furuta-qube-hw@v1}
  - {id: cartpole-hw@v1}
  - {id: cartpole-ip02-hw@v1, fractions: []}    # test-only rig: zero-shot models only
budgets:
  "*": {}
