# control-smoke: the closed-loop track end to end in seconds per controller (tests, CI):
# the small preset of cartpole-random-pink, a few episodes, fewer MPPI samples, tiny training budgets.
name: control-smoke
description: closed-loop smoke test, small preset, 5 episodes
dataset: {id: cartpole-random-pink@v1, preset: small}
c: 32
m: 32
task:
  name: balance
  duration_s: 5.0
  params: nominal
  init: {x: [-0.2, 0.2], x_dot: [-0.1, 0.1], theta: [-0.2, 0.2], theta_dot: [-0.1, 0.1]}
  limits: {theta_deg: 12, x: 2.4}
  cost: {q: [1.0, 0.1, 10.0, 0.1], r: 0.01}
  terminate_on_failure: true
episodes: 5
seed: 0
threads: 1
mpc:
  method: mppi
  horizon: 32
  samples: 64
  iterations: 1
  temperature: 1.0
  noise_std: 2.0
  terminal_weight: 50.0
  constraint_penalty: 100.0
training:
  fractions: [1.0]                          # of the small training pool: 400 trajectories
  repeats: 1
open_loop: {split: val, max_windows: 100}
budgets:
  fnn: {max_epochs: 5, steps_per_epoch: 50, max_seconds: 5}
  st: {steps: 3, max_seconds: 1, val_every: 3, val_max_rows: 64}
  fm-ft: {steps: 1, max_seconds: 1, val_every: 1, val_max_rows: 32}
  fm-ft-control: {steps: 1, max_seconds: 1, val_every: 1, val_max_rows: 32}
  "*": {}
