# ft-budget: is fine-tuning held back by quick's 40 s wall-clock cap? In quick, fm-ft gets about
# 60 optimizer steps per fit on one CPU thread, while its own schedule is 10 epochs (at most
# 3,000 steps): about 63 steps at 2 % and 313 at 10 %. Here the transformers (fm-ft, st) get
# 240 s per fit, enough for fm-ft to finish its whole schedule at 2 % and 10 %; fnn and lr keep
# quick's budgets as the bar to beat. Everything else is quick's: the same datasets, the same
# first 500 test windows, c = m = 32. Furuta is left out: at 2 % fm-ft's 10 epochs end in about
# 8 s there, so more wall time changes nothing; 100 % (3,000 steps, about 35 min a fit) is left
# to a GPU.
name: ft-budget
description: fine-tuning budget study; 240 s per transformer fit (6x quick) at 2 % and 10 %, 2 repeats
c: 32
m: 32
fractions: [0.02, 0.1]
repeats: 2
zero_shot_repeats: 1
seed: 0
batch_size: 1024
example_window: 0
timeouts: {fit_s: 480, predict_s: 120}
datasets:
  - {id: cartpole-fixed-zero@v1, max_test_windows: 500}
  - {id: cartpole-random-pink@v1, max_test_windows: 500}
  - {id: cartpole-hw@v1, max_test_windows: 500}
budgets:
  fnn: {max_epochs: 30, max_seconds: 20}
  st: {max_seconds: 240}
  fm-ft: {max_seconds: 240}
  fm-ft-control: {max_seconds: 240}
  "*": {}
