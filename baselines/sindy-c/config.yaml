# How `sindy-c` is built: dynfm.models.get("sindy-c", **options). Needs the extra [peers] (pysindy).
model: sindy-c
kind: from-scratch
options:
  libraries: [poly1, poly2, poly3, poly2+fourier1]  # chosen on validation windows
  thresholds: [0.01, 0.03, 0.1, 0.3]               # STLSQ thresholds, chosen on validation windows
  max_rows: 100000                                  # training one-step targets at most (a seeded subsample)
  clip_stds: 50.0                                   # a rollout state beyond ±50 training stds is clipped and counted
