# smoke: CI. Every built-in model end to end on the `small` preset of each evaluation dataset,
# in a couple of minutes on two CPU cores. Tiny training budgets: this checks that the pipeline
# works and the numbers are sane, not which model is best.
name: smoke
description: CI smoke test, every built-in model on the small presets in minutes
c: 32
m: 32
fractions: [0.1, 1.0]       # of the small training pools (400 simulated / ~110 recorded windows)
repeats: 1                  # the range over repeats needs quick or paper; smoke checks the pipeline
zero_shot_repeats: 1
seed: 0
batch_size: 512
example_window: 0
timeouts: {fit_s: 120, predict_s: 60}
datasets:
  - {id: cartpole-fixed-zero@v1, preset: small, max_test_windows: 64}
  - {id: cartpole-random-pink@v1, preset: small, max_test_windows: 64}
  - {id: furuta-qube-hw@v1, preset: small, max_test_windows: 64}
  - {id: cartpole-hw@v1, preset: small, max_test_windows: 64}
  - {id: cartpole-ip02-hw@v1, preset: small, fractions: [], max_test_windows: 64}   # test-only rig: zero-shot only
budgets:                    # constructor options per built-in model (see baselines/<name>/)
  fnn: {max_epochs: 2, steps_per_epoch: 10, max_seconds: 1}
  st: {steps: 3, max_seconds: 1, val_every: 3, val_max_rows: 64}
  fm-ft: {steps: 1, max_seconds: 1, val_every: 1, val_max_rows: 32}   # 3.4 M parameters: one step on CPU
  fm-ft-control: {steps: 1, max_seconds: 1, val_every: 1, val_max_rows: 32}
  "*": {}
