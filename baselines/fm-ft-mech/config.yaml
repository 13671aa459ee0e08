# How `fm-ft-mech` is built: dynfm.models.get("fm-ft-mech", **options) — fm-pre-mech's weights,
# fine-tuned by fit() with the second recipe (docs/recipe.md), in the training pool's units.
model: fm-ft-mech
kind: fine-tuned
options:
  lr: 0.003               # chosen on validation windows: the fm-size grid of docs/recipe.md
  steps: 400              # a step budget: the data is cycled, so it does not shrink with the pool
  epochs: null
  batch_size: 16          # 400 × 16: the step-budgeted protocols' budget, the same as st's
  warmup_frac: 0.05       # warm-up = 5 % of the planned steps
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
