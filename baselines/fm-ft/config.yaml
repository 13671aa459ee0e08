# How `fm-ft` is built (the second recipe, docs/recipe.md): dynfm.models.get("fm-ft", **options) —
# fm-pre's weights (baselines/fm-pre), fine-tuned by fit() with R2_FINETUNE
# (src/dynfm/models/foundation.py), in the training pool's units. The first recipe's is fm-ft-r1.
model: fm-ft
kind: fine-tuned
options:
  lr: 0.003               # chosen on validation windows: the fm-size grid of docs/recipe.md
  # learning-rate grid: see docs/recipe.md
  steps: 400              # a step budget: the data is cycled, so it does not shrink with the pool
  epochs: null
  batch_size: 16          # 400 × 16: the step-budgeted protocols' budget, the same as st's
  warmup_frac: 0.05       # warm-up = 5 % of the planned steps
  min_lr_ratio: 0.1       # cosine decay to 0.1 × lr
  weight_decay: 0.01
  state_noise: 0.05       # Gaussian noise on the observed input states (normalized units), as in the grid
  huber_delta: null       # MSE ...
  loss_units: data        # ... in the pool-standardized units of the benchmark's nmse
  val_metric: mse         # validation and the kept weights on the benchmark's MSE
  seq_len: 64
  ctx_min: 32             # the protocol's context
  ctx_max: 32
  val_context: 32
  val_every: 50
  patience: null          # the whole schedule runs; the best validation weights are kept
  precision: auto
