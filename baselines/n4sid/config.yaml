# How `n4sid` is built: dynfm.models.get("n4sid", **options). numpy only (no extra needed).
model: n4sid
kind: from-scratch
options:
  block_rows: [5, 10, 16]                  # Hankel block rows i; chosen on validation windows
  orders: [2, 4, 6, 8, 12, 16, 24, 32, 48] # state dimension n <= i·d_x; chosen on validation windows
  chunk: 2000                              # trajectories per Gram-matrix chunk (memory only)
  clip_stds: 50.0                          # a rollout state beyond ±50 training stds is clipped and counted
