# ip02-fewshot-holdout: ip02-fewshot-steps (train on one recorded run of the held-out IP02 rig, test
# on the other three, quick-steps' budgets) with a validation that is not the training windows: the
# last 25 % of the training run's windows are held out for validation (best step, fnn's early
# stopping, lr's ridge), and the windows that overlap them are dropped from training
# (docs/protocols.md, "val_holdout"). Its scores differ from ip02-fewshot-steps' in what chose the
# fit and in the windows trained on (18 of the run's 28, not all 28): the two are separate boards.
name: ip02-fewshot-holdout
description: held-out IP02 rig; train on the first 75 % of 1 recorded run, validate on its last 25 %, test on the other 3; step budgets as quick-steps
c: 32
m: 32
fractions: [1.0]
repeats: 5
zero_shot_repeats: 1
seed: 0
batch_size: 1024
example_window: 0
timeouts: {fit_s: 1800, predict_s: 300}
datasets:
  - id: cartpole-ip02-hw@v1
    fractions: [1.0]
    splits: {train: fewshot-train, test: fewshot-test}
    val_holdout: {last_fraction: 0.25}
budgets:
  fnn: {max_epochs: 200, max_steps: 6000, max_seconds: 600}
  fnn-paper: {max_epochs: 200, max_steps: 6000, max_seconds: 600}
  st: {steps: 400, batch_size: 16, epochs: null, max_seconds: 1200}
  fm-ft: {steps: 400, batch_size: 16, epochs: null, max_seconds: 1200}
  fm-ft-mech: {steps: 400, batch_size: 16, epochs: null, max_seconds: 1200}
  "*": {}
