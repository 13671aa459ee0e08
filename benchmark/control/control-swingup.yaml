# control-swingup: the closed-loop track's harder task. Swing the nominal cart-pole of
# cartpole-random-pink@v1 up from hanging (θ = π plus a small draw) and hold it: success = the pole
# within ±12° of upright over the last 2 s of an 8 s episode, the cart within ±2.4 m throughout.
# The controller is control-steps' MPPI (128 candidates in one predict call, horizon 32), with a
# wider exploration noise (5 N, half the force limit): swing-up needs large forces that a 2 N noise
# rarely samples. The MPC with the oracle swings up every episode of a validation pilot (seeds of
# its own) with these settings. Budgets are quick-steps', as in control-steps; 10 episodes.
name: control-swingup
description: closed-loop swing-up at quick-steps' step budgets, 10 episodes, 3 fractions
dataset: {id: cartpole-random-pink@v1}
c: 32
m: 32
task:
  name: swingup
  duration_s: 8.0
  settle_s: 2.0                             # the pole must be up over the last 2 s
  params: nominal
  init: {x: [-0.1, 0.1], x_dot: [-0.05, 0.05], theta: [-0.1, 0.1], theta_dot: [-0.05, 0.05]}   # θ: offset from hanging
  limits: {theta_deg: 12, x: 2.4}
  cost: {q: [1.0, 0.1, 10.0, 0.1], r: 0.01} # θ wrapped to (-π, π]
  terminate_on_failure: false               # a swing-up leaves the pole limits on its way up
episodes: 10
seed: 1000
threads: 1
mpc:
  method: mppi
  horizon: 32
  samples: 128
  iterations: 1
  temperature: 1.0
  noise_std: 5.0                            # N
  terminal_weight: 50.0
  constraint_penalty: 100.0
training:
  fractions: [0.02, 0.1, 1.0]
  repeats: 1
open_loop: {split: val, max_windows: 256, leaderboard: quick-steps}
budgets:                                    # quick-steps' budgets
  fnn: {max_epochs: 30, max_steps: 6000, max_seconds: 600}
  fnn-paper: {max_epochs: 30, max_steps: 6000, max_seconds: 600}
  st: {steps: 400, batch_size: 16, epochs: null, max_seconds: 1200}
  fm-ft: {steps: 400, batch_size: 16, epochs: null, max_seconds: 1200}
  fm-ft-mech: {steps: 400, batch_size: 16, epochs: null, max_seconds: 1200}
  "*": {}
