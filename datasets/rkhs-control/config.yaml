# rkhs-control: beyond the paper - RKHS vector fields f(x, u) driven by pink-noise and step inputs.
# Every hyperparameter the paper leaves open is chosen here; the card (README.md) explains why.
# v2 = v1's generator in the portable arithmetic (generator.arith), the same bytes on every CPU;
# v1 (numpy's float32 SIMD arithmetic) is rebuilt from its own manifest (datasets/rkhs-control/v1/).
id: rkhs-control
version: v2
builder: rkhs
title: Synthetic trajectories of controlled vector fields f(x, u) sampled from an RBF-kernel RKHS on the joint (x, u) space
source: generated
has_simulator: true
schema:
  L: 64
  d_x: 4              # x is zero-padded to 4 dims; column d_x holds each row's true dimension
  d_u: 1
  state_names: [x1, x2, x3, x4]
  state_units: ["-", "-", "-", "-"]
  action_names: [u]
  action_units: ["-"]
generator:
  d_x: [1, 2, 3, 4]   # state dimension, uniform per trajectory
  x_min: -2.0         # support points and initial states uniform in [x_min, x_max]^d_x
  x_max: 2.0
  n_support: 16
  lengthscale: [0.8, 2.0]   # uniform per trajectory (a fixed number is allowed too)
  sigma2: 1.0
  sigma_alpha: 1.0
  norm_min: 0.5        # target RKHS norm of each component, uniform in [norm_min, norm_max]
  norm_max: 4.0
  dt: 0.05
  context: 32          # the context / prediction split of the TV-difference criterion
  tv_min: 0.5
  tv_max: 6.0
  tv_delta: 5.0        # slightly below tv_max - tv_min, as in the paper
  n_bins: 10
  x_guard: 20.0        # divergence guard: |x| must stay below this
  batch: 4096
  arith: portable      # correctly rounded operations only, sums in index order: CPU-independent bytes
  actions:             # the kernel acts on (x, u): support points also uniform in [u_min, u_max]^d_u
    u_min: -1.0
    u_max: 1.0
    p_step: 0.5        # share of piecewise-constant step inputs (1-4 switches); the rest is pink noise
splits:
  train: 1000000
  val: 10000
  test: 10000
shard_size: 50000
seed: 20250202
protocol:
  fractions: []
  repeats: 0
presets:
  small:
    splits: {train: 4000, val: 500, test: 500}
    shard_size: 500
  bench20k:            # the load benchmark: a 20,000-trajectory training split
    splits: {train: 20000, val: 1000, test: 1000}
    shard_size: 20000
