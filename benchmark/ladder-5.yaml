# ladder-5: rung 5 of the budget ladder at 2 % of the training data (docs/protocols.md, "Budget
# ladders"): the four paper datasets and quick-steps' test windows, every training budget a power of 4 of
# rung 1's. st, fm-ft and fm-ft-mech run 25,600 optimizer steps of 16 windows (their recipe, chosen on
# validation windows; only the schedule's length changes, and validation runs 8 times a schedule); fnn and
# fnn-paper at most 256 epochs (their recipe's early stopping, no step cap); lr is closed form (its rows are
# rung 1's). Every ok record of a fit carries its cost (require_cost). max_seconds is only a guard.
name: ladder-5
description: "budget ladder at 2 %, rung 5: transformers 25,600 steps of 16 windows, fnn at most 256 epochs; 2 repeats"
c: 32
m: 32
fractions: [0.02]
repeats: 2
zero_shot_repeats: 1
seed: 0
batch_size: 1024
example_window: 0
timeouts: {fit_s: 43200, predict_s: 600}
require_cost: true
ladder: {name: ladder, rung: 5}
datasets:
  - {id: cartpole-fixed-zero@v1, max_test_windows: 500}
  - {id: cartpole-random-pink@v1, max_test_windows: 500}
  - {id: furuta-qube-hw@v1, max_test_windows: 500}
  - {id: cartpole-hw@v1, max_test_windows: 500}
budgets:
  fnn: {max_epochs: 256, max_steps: null, max_seconds: 43200}
  fnn-paper: {max_epochs: 256, max_steps: null, max_seconds: 43200}
  st: {steps: 25600, batch_size: 16, epochs: null, val_every: 3200, max_seconds: 43200}
  fm-ft: {steps: 25600, batch_size: 16, epochs: null, val_every: 3200, max_seconds: 43200}
  fm-ft-mech: {steps: 25600, batch_size: 16, epochs: null, val_every: 3200, max_seconds: 43200}
  "*": {}
