# sysid-steps: system identification's standard recordings (nonlinearbenchmark.org's Silverbox and
# Cascaded Tanks) at quick-steps' budgets. Beside the window MSE, every run is also scored by the
# field's metric: free-run simulation RMSE over the whole test record (the model is started from
# the record's first c measured samples and fed the measured input, window by window on its own
# predictions; dynfm.harness.simulation), in mV for Silverbox and V for Cascaded Tanks.
name: sysid-steps
description: Silverbox and Cascaded Tanks, window MSE and free-run simulation RMSE over the test record, step budgets
c: 32
m: 32
fractions: [0.02, 0.1, 1.0]
repeats: 5
zero_shot_repeats: 1
seed: 0
batch_size: 1024
example_window: 0
timeouts: {fit_s: 1800, predict_s: 600}
datasets:
  - {id: silverbox-hw@v1, simulation: {unit: mV, scale: 1000}}
  - {id: cascaded-tanks-hw@v1, fractions: [0.1, 1.0], simulation: {unit: V, scale: 1}}   # 23 training windows
budgets:
  fnn: {max_epochs: 30, max_steps: 6000, max_seconds: 600}
  fnn-paper: {max_epochs: 30, max_steps: 6000, max_seconds: 600}
  st: {steps: 400, batch_size: 16, epochs: null, max_seconds: 1200}
  fm-ft: {steps: 400, batch_size: 16, epochs: null, max_seconds: 1200}
  fm-ft-mech: {steps: 400, batch_size: 16, epochs: null, max_seconds: 1200}
  "*": {}
