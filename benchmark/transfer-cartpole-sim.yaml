# transfer-cartpole-sim: trained on one cart-pole dataset, tested on another of the same schema.
# Every trained model fits on the randomized, pink-noise-driven simulated cart-pole
# (cartpole-random-pink: parameters and friction drawn per trajectory, force in N, dt 0.02 s) and
# is scored on the nominal, unactuated one (cartpole-fixed-zero: Gymnasium's parameters, u = 0,
# started near upright, same dt): does what a model learned from varied, driven data carry over to
# the one system it never saw alone? Zero-shot models run on the test side as usual.
#
# Why not cartpole-hw -> cartpole-ip02-hw, the pair a lab with a second rig would ask about first:
# the two rigs do not share a schema. cartpole-hw's action is a normalized motor command `Q` (unit
# 1) logged at about 50 Hz; cartpole-ip02-hw's is a force in N at 100 Hz. `dynfm bench run` refuses
# that pair before any run (field datasets[0].train_on, schema.action_names). A rig of your own
# that logs a force in N at 50 Hz (or 100 Hz, imported with --resample-factor 2) pairs with
# cartpole-random-pink: docs/protocols.md has that protocol, docs/submitting.md the commands.
name: transfer-cartpole-sim
description: train on the randomized pink-noise cart-pole, test on the fixed unactuated one (same schema)
c: 32
m: 32
fractions: [0.02, 0.1, 1.0]   # of cartpole-random-pink's training pool (its manifest's subsets)
repeats: 3
zero_shot_repeats: 1
seed: 0
batch_size: 1024
example_window: 0
timeouts: {fit_s: 300, predict_s: 120}
datasets:
  - id: cartpole-fixed-zero@v1            # tested on (its test split)
    train_on: cartpole-random-pink@v1     # trained on its train subsets, validated on its val split
    dt_tolerance: 0.01                    # both simulate at dt = 0.02 s exactly
    max_test_windows: 500
budgets:                                  # quick's wall-clock budgets
  fnn: {max_epochs: 30, max_seconds: 20}
  fnn-paper: {max_epochs: 30, max_seconds: 20}
  st: {max_seconds: 40}
  fm-ft: {max_seconds: 40}
  fm-ft-control: {max_seconds: 40}
  "*": {}
