# rkhs-mech: beyond the paper - RKHS fields with the structure of mechanical systems, q'' = f(q, q', u).
# Every range is chosen here; the card (README.md) gives the reason for each.
id: rkhs-mech
version: v1
builder: rkhs-mech
title: Synthetic second-order (mechanical) systems q'' = -Kq - Cq' + Bu + f(q, q', u) with RBF-kernel RKHS terms, driven by steps, pink noise and feedback
source: generated
has_simulator: true
schema:
  L: 64
  d_x: 4              # x is zero-padded to 4 dims; column d_x holds each row's true dimension (2 or 4)
  d_u: 2              # u is zero-padded to 2 inputs; column d_u holds each row's true count (0, 1 or 2)
  state_names: [x1, x2, x3, x4]   # per row, params.order says which of (q, q') each column holds
  state_units: ["-", "-", "-", "-"]
  action_names: [u1, u2]
  action_units: ["-", "-"]
generator:
  k: [1, 2]                 # generalized coordinates q; the state is (q, q'), d_x = 2k
  k_weights: [0.3, 0.7]     # every evaluation system has k = 2
  d_u: [0, 1, 2]            # inputs per trajectory
  d_u_weights: [0.15, 0.6, 0.25]
  order:                    # stored state order: the evaluation sets' two orders, or a random permutation
    blocked: 0.35           # [q1, q2, q1', q2'] (furuta-qube-hw)
    interleaved: 0.35       # [q1, q1', q2, q2'] (the cart-poles)
    random: 0.3
  dt: [0.01, 0.05]          # s, log-uniform per trajectory (stored per row in the dt column)
  substeps: 2               # semi-implicit Euler steps per sample (h = dt/2 <= 25 ms)
  omega: [1.0, 12.0]        # rad/s, the trajectory's frequency scale, log-uniform
  mode_ratio: [0.5, 2.0]    # each mode's frequency omega_i = r_i * omega, r_i log-uniform
  modes: {stable: 0.5, unstable: 0.3, free: 0.2}   # stiffness +omega_i^2, -omega_i^2 or 0 per mode
  zeta: [0.0, 0.7]          # damping ratio per mode, uniform
  limit_cycle:              # van der Pol instead of viscous damping: -mu*omega*(1 - q^2/A^2) q'
    p: 0.15
    mu: [0.3, 2.0]
    amplitude: [0.3, 1.5]   # A
  input_gain: [0.5, 2.0]    # length of each column of B in units of omega^2 per unit input
  x0_amplitude: [0.05, 1.5] # a0, log-uniform: q0 = a0 U[-1, 1], q0' = omega a0 U[-1, 1]
  rkhs:                     # f_i on z = (q, q'/omega, u): the paper's recipe
    n_support: 16
    z_range: [-2.0, 2.0]    # support points uniform here (the u coordinates scaled to +-u_max)
    lengthscale: [0.8, 2.0]
    sigma2: 1.0
    sigma_alpha: 1.0
    norm: [0.2, 2.0]        # RKHS norm of each f_i in units of omega^2, uniform
  inputs:
    u_max: 1.0              # every input saturates at +-u_max
    kinds: {step: 0.25, pink: 0.35, feedback: 0.4}
    step_switches: [1, 4]   # step inputs: switches at uniform times, levels uniform in [-u_max, u_max]
    pink_std: [0.2, 0.6]    # pink-noise inputs: std before saturation
    feedback_kp: [0.5, 4.0] # feedback u = -Kp (q - r) - Kd q' + noise; Kp = kp omega^2 pinv(B)
    feedback_kd: [0.3, 2.0] # Kd = kd omega pinv(B)
    feedback_noise: [0.05, 0.3]   # std of the pink noise added to the feedback
    reference_switches: [0, 3]    # the reference r: a step signal of amplitude a0
  noise:                    # on the stored states; the clean ones are kept in column x_clean
    p: 0.5                  # share of trajectories with measurement noise
    std: [0.002, 0.05]      # noise std relative to each channel's std, log-uniform
    p_quant: 0.5            # share with quantized positions
    quant: [0.001, 0.02]    # quantization step relative to the position's range, log-uniform
  x_guard: 10.0             # divergence guard on (q, q'/omega)
  context: 32
  tv_min: 0.3               # TV of (q, q'/omega), the clean states
  tv_max: 30.0
  tv_delta: 20.0
  tv_bins: log              # TV spans two decades: geometric bins
  n_bins: 10
  batch: 8192
  oversample: 1.3
splits:
  train: 1000000
  val: 10000
  test: 10000
shard_size: 50000
seed: 20250303
protocol:
  fractions: []
  repeats: 0
presets:
  small:
    splits: {train: 4000, val: 500, test: 500}
    shard_size: 2000
