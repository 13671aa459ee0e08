# How `gbm-narx` is built: dynfm.models.get("gbm-narx", **options). Needs the extra [peers] (lightgbm).
model: gbm-narx
kind: from-scratch
options:
  window: 32                # (x, u) pairs per window, lr's features (dynfm.models.linear.window_design)
  n_estimators: 200         # boosting rounds per state dimension at most; the best round chosen on validation
  learning_rate: 0.1
  num_leaves: 31            # LightGBM's default
  min_child_samples: 20     # LightGBM's default
  max_bin: 63               # histogram bins per feature (LightGBM's default is 255; 63 for speed on one core)
  early_stopping_rounds: 20 # on the validation one-step loss
  max_rows: 50000           # training one-step targets at most (a seeded subsample)
  max_val_rows: 20000
  threads: 1
