# control: the closed-loop track (docs/control.md) — does a better predictor make a better controller?
# Balance on the nominal cart-pole of cartpole-random-pink@v1 (the midpoint of its parameter box),
# MPPI over each model, the LQR and MPC-with-the-oracle references, 20 seeded episodes each.
# The models are trained by `fit` on the dataset's fraction subsets, as in the open-loop protocols.
name: control
description: closed-loop balance, every built-in model that takes actions, 20 episodes, 3 fractions
dataset: {id: cartpole-random-pink@v1}
c: 32
m: 32
task:
  name: balance
  duration_s: 5.0
  params: nominal
  init: {x: [-0.2, 0.2], x_dot: [-0.1, 0.1], theta: [-0.2, 0.2], theta_dot: [-0.1, 0.1]}
  limits: {theta_deg: 12, x: 2.4}          # Gymnasium's CartPole limits
  cost: {q: [1.0, 0.1, 10.0, 0.1], r: 0.01}
  terminate_on_failure: true
episodes: 20
seed: 0
threads: 1                                  # the latency target is per CPU thread
mpc:
  method: mppi
  horizon: 32                               # <= m
  samples: 128                              # candidates per control step, one predict call
  iterations: 1
  temperature: 1.0
  noise_std: 2.0                            # N
  terminal_weight: 50.0
  constraint_penalty: 100.0
training:
  fractions: [0.02, 0.1, 1.0]
  repeats: 1
open_loop: {split: val, max_windows: 256}
budgets:                                    # the quick protocol's budgets (benchmark/quick.yaml)
  fnn: {max_seconds: 60}
  st: {max_seconds: 40}
  fm-ft: {max_seconds: 40}
  fm-ft-control: {max_seconds: 40}
  "*": {}
