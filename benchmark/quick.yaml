# quick: the whole matrix on one CPU box in a few hours. The full datasets and the paper's
# fractions, but 5 repeats, the first 500 test windows, and wall-clock training budgets.
name: quick
description: one 2-core CPU box, about two hours of training for all models (dynfm bench plan); full datasets, 5 repeats, capped training time
c: 32
m: 32
fractions: [0.02, 0.1, 1.0]
repeats: 5
zero_shot_repeats: 1
seed: 0
batch_size: 1024
example_window: 0
timeouts: {fit_s: 300, predict_s: 120}
datasets:
  - {id: cartpole-fixed-zero@v1, max_test_windows: 500}
  - {id: cartpole-random-pink@v1, max_test_windows: 500}
  - {id: furuta-qube-hw@v1, max_test_windows: 500}
  - {id: cartpole-hw@v1, max_test_windows: 500}
  - {id: cartpole-ip02-hw@v1, fractions: []}    # test-only rig: zero-shot models only
budgets:
  fnn: {max_epochs: 30, max_seconds: 20}
  st: {max_seconds: 40}
  fm-ft: {max_seconds: 40}
  fm-ft-control: {max_seconds: 40}
  "*": {}
