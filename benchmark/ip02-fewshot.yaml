# ip02-fewshot: the held-out Quanser IP02 rig, few-shot. Train on one real swing-up
# (split fewshot-train, 28 windows, about 5 s of data) and test on the other three runs
# (split fewshot-test, 86 windows); zero-shot models are scored on the same three runs, so the
# table says what one recording is worth against no recording at all. With one run there is no
# held-out validation data: the training run doubles as validation (early stopping sees only it).
name: ip02-fewshot
description: held-out IP02 rig; train on 1 recorded run, test on the other 3
c: 32
m: 32
fractions: [1.0]
repeats: 5
zero_shot_repeats: 1
seed: 0
batch_size: 1024
example_window: 0
timeouts: {fit_s: 300, predict_s: 120}
datasets:
  - id: cartpole-ip02-hw@v1
    fractions: [1.0]
    splits: {train: fewshot-train, val: fewshot-train, test: fewshot-test}
budgets:
  fnn: {max_epochs: 200, max_seconds: 20}
  st: {max_seconds: 40}
  fm-ft: {max_seconds: 40}
  fm-ft-control: {max_seconds: 40}
  "*": {}
