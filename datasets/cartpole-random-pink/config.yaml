# cartpole-random-pink: cart-poles with parameters drawn per trajectory, driven by a pink-noise force.
id: cartpole-random-pink
version: v1
builder: cartpole-sim
title: Simulated cart-pole, parameters and viscous friction randomized per trajectory, pink-noise force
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
  dt: 0.02
  substeps: 4         # RK4 steps of 5 ms per sample: pinned, part of the version
  params:             # [low, high]: uniform per trajectory; the draws are in each row's params
    m_cart: [0.5, 2.0]     # kg (Gymnasium: 1.0)
    m_pole: [0.05, 0.5]    # kg (Gymnasium: 0.1)
    l: [0.25, 1.0]         # m, half-length (Gymnasium: 0.5)
    g: 9.8
    b_cart: [0.0, 1.0]     # N s/m, viscous cart friction
    b_pole: [0.0, 0.01]    # N m s/rad, viscous pivot friction
  x0:                 # initial state, uniform per component: the pole starts at any angle
    x: [-1.0, 1.0]
    x_dot: [-1.0, 1.0]
    theta: [-3.141592653589793, 3.141592653589793]
    theta_dot: [-2.0, 2.0]
  action:
    kind: pink        # 1/f power spectrum over the 64 steps, zero mean, unit std before scaling
    std: [1.0, 5.0]   # N, std of the unclipped force, uniform per trajectory (stored as force_std)
    clip: 10.0        # N, then clipped to Gymnasium's force magnitude (stored as force_clip)
splits:
  train: 20000
  val: 2000
  test: 2000
shard_size: 5000
seed: 1002
protocol:
  fractions: [0.02, 0.1, 1.0]
  repeats: 20
presets:
  small:
    splits: {train: 400, val: 100, test: 100}
    shard_size: 200
