# control-steps: the closed-loop track at quick-steps' training budgets (benchmark/quick-steps.yaml),
# so that each model is fitted as it is on the committed open-loop leaderboard of the second recipe:
# st and every fine-tuned transformer 400 optimizer steps of 16 windows, fnn and fnn-paper 30 epochs
# capped at 6,000 steps; max_seconds only a guard. Everything else is `control`'s: balance on the
# nominal cart-pole of cartpole-random-pink@v1, MPPI with 128 candidates in one predict call, the
# LQR and MPC-with-the-oracle references, 20 seeded episodes, fractions 2 / 10 / 100 %.
name: control-steps
description: closed-loop balance at quick-steps' step budgets, 20 episodes, 3 fractions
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
open_loop: {split: val, max_windows: 256, leaderboard: quick-steps}   # the committed median beside it: quick-steps
budgets:                                    # quick-steps' budgets
  fnn: {max_epochs: 30, max_steps: 6000, max_seconds: 600}
  fnn-paper: {max_epochs: 30, max_steps: 6000, max_seconds: 600}
  st: {steps: 400, batch_size: 16, epochs: null, max_seconds: 1200}
  fm-ft: {steps: 400, batch_size: 16, epochs: null, max_seconds: 1200}
  fm-ft-mech: {steps: 400, batch_size: 16, epochs: null, max_seconds: 1200}
  "*": {}
