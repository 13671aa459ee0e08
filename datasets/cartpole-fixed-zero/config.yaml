# cartpole-fixed-zero: the Barto/Gymnasium frictionless cart-pole, u = 0, falling freely from near upright.
id: cartpole-fixed-zero
version: v1
builder: cartpole-sim
title: Simulated frictionless cart-pole (Gymnasium defaults), no input, pole falling from near upright
source: generated
has_simulator: true
schema:
  L: 64
  d_x: 4
  d_u: 1
  state_names: [x, x_dot, theta, theta_dot]
  state_units: [m, m/s, rad, rad/s]
  action_names: [force]
  action_units: [N]
generator:
  dt: 0.02            # Gymnasium's tau
  substeps: 4         # RK4 steps of 5 ms per sample: pinned, part of the version
  params:             # Gymnasium CartPole-v1 defaults, no friction
    m_cart: 1.0
    m_pole: 0.1
    l: 0.5            # half-length of the pole (uniform rod)
    g: 9.8
    b_cart: 0.0
    b_pole: 0.0
  x0:                 # Gymnasium's reset: every component uniform in [-0.05, 0.05]
    x: [-0.05, 0.05]
    x_dot: [-0.05, 0.05]
    theta: [-0.05, 0.05]
    theta_dot: [-0.05, 0.05]
  action:
    kind: zero
splits:
  train: 20000
  val: 2000
  test: 2000
shard_size: 5000
seed: 1001
protocol:
  fractions: [0.02, 0.1, 1.0]
  repeats: 20
presets:
  small:
    splits: {train: 400, val: 100, test: 100}
    shard_size: 200
