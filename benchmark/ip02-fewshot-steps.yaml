# ip02-fewshot-steps: ip02-fewshot (train on one recorded run of the held-out IP02 rig, test on the
# other three) with quick-steps' budgets in optimizer steps.
name: ip02-fewshot-steps
description: held-out IP02 rig; train on 1 recorded run, test on the other 3; step budgets as quick-steps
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
    splits: {train: fewshot-train, val: fewshot-train, test: fewshot-test}
budgets:
  fnn: {max_epochs: 200, max_steps: 6000, max_seconds: 600}
  fnn-paper: {max_epochs: 200, max_steps: 6000, max_seconds: 600}
  st: {steps: 400, batch_size: 16, epochs: null, max_seconds: 1200}
  fm-ft: {steps: 400, batch_size: 16, epochs: null, max_seconds: 1200}
  fm-ft-mech: {steps: 400, batch_size: 16, epochs: null, max_seconds: 1200}
  "*": {}
