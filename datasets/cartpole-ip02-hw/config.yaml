# cartpole-ip02-hw: 4 real swing-ups on a Quanser IP02 cart-pole (DFKI RIC), a held-out second rig (test only).
id: cartpole-ip02-hw
version: v1
builder: cartpole-ip02
title: Real cart-pole swing-ups on a Quanser IP02 (100 Hz, force in N), test-only held-out rig with few-shot splits
source: recorded
has_simulator: false
schema:
  L: 64
  d_x: 4
  d_u: 1
  state_names: [x, x_dot, theta, theta_dot]
  state_units: [m, m/s, rad, rad/s]
  action_names: [force]
  action_units: [N]
generator:
  time: time
  states: [cart_pos, cart_vel, pend_pos, pend_vel]   # velocities as logged
  actions: [force]
  stride: 16                   # short runs (about 5 s): windows overlap by 3/4
  gap_tolerance: 0.5
  on_bad_file: refuse
splits:
  by: file
  test: all                    # every run is a test run; nothing here is for training
  fewshot_train: [167332rtc.csv]   # extra splits: fewshot-train (this run), fewshot-test (the other 3)
runs_per_shard: 1
seed: 4001
protocol:
  fractions: []
  repeats: 0
presets:
  small: {}                    # the dataset is already small: the preset is the full set
# Upstream (DFKI RIC robust_codesign @ fb4dbdd, BSD-3-Clause): path relative to results/cart_pole/realExperiments/
upstream:
  - {path: 167332dirtran.csv, sha256: ff98e6d32a2c27920537e19d42d2f9499685bd9fb7048b6db6d415896d62f7e0, url: 'https://raw.githubusercontent.com/dfki-ric-underactuated-lab/robust_codesign/fb4dbdd855ae4b8ba6c3f0a596ff40b3d6d51935/results/cart_pole/realExperiments/167332dirtran.csv'}
  - {path: 167332dirtrandist.csv, sha256: b9d342f26e46aec069ee6ae33ceba70734645e76576eafc0bbc47381a7c79d01, url: 'https://raw.githubusercontent.com/dfki-ric-underactuated-lab/robust_codesign/fb4dbdd855ae4b8ba6c3f0a596ff40b3d6d51935/results/cart_pole/realExperiments/167332dirtrandist.csv'}
  - {path: 167332rtc.csv, sha256: 8074c448235d7cc18340956441d110dc4b5c287ebf73c9bae2f60d8bf81291fc, url: 'https://raw.githubusercontent.com/dfki-ric-underactuated-lab/robust_codesign/fb4dbdd855ae4b8ba6c3f0a596ff40b3d6d51935/results/cart_pole/realExperiments/167332rtc.csv'}
  - {path: 167332rtcdist.csv, sha256: ca072c056207be5e14599e6f6b85ff3bfd262f5df44b858cf1edcea4f275202a, url: 'https://raw.githubusercontent.com/dfki-ric-underactuated-lab/robust_codesign/fb4dbdd855ae4b8ba6c3f0a596ff40b3d6d51935/results/cart_pole/realExperiments/167332rtcdist.csv'}
