# quick-steps: quick's matrix with training budgets in optimizer steps instead of seconds, so a
# score does not depend on the machine's speed or on what else shares its CPU. st and every fine-
# tuned transformer get the same budget (400 steps of 16 windows, data cycled); fnn and fnn-paper
# 30 epochs capped at 6,000 steps. max_seconds is only a guard: a fit it stops says so in its record.
name: quick-steps
description: quick's matrix (full datasets, 5 repeats, 500 test windows) at step budgets; about 4 h on one 2-core CPU box (dynfm bench plan)
c: 32
m: 32
fractions: [0.02, 0.1, 1.0]
repeats: 5
zero_shot_repeats: 1
seed: 0
batch_size: 1024
example_window: 0
timeouts: {fit_s: 1800, predict_s: 300}
datasets:
  - {id: cartpole-fixed-zero@v1, max_test_windows: 500}
  - {id: cartpole-random-pink@v1, max_test_windows: 500}
  - {id: furuta-qube-hw@v1, max_test_windows: 500}
  - {id: cartpole-hw@v1, max_test_windows: 500}
  - {id: cartpole-ip02-hw@v1, fractions: []}    # test-only rig: zero-shot models only
budgets:
  fnn: {max_epochs: 30, max_steps: 6000, max_seconds: 600}
  fnn-paper: {max_epochs: 30, max_steps: 6000, max_seconds: 600}
  st: {steps: 400, batch_size: 16, epochs: null, max_seconds: 1200}
  fm-ft: {steps: 400, batch_size: 16, epochs: null, max_seconds: 1200}
  fm-ft-mech: {steps: 400, batch_size: 16, epochs: null, max_seconds: 1200}
  "*": {}
