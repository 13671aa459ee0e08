# How `st` is built (the second recipe, docs/recipe.md): dynfm.models.get("st", **options) —
# st-200k-r2-fit (residual head, level/scale inputs, the in-context fit) trained from scratch by fit() with ST_R2_TRAIN
# (src/dynfm/models/small_transformer.py), in the training pool's units. The first recipe's is st-r1.
model: st
kind: from-scratch
options:
  config: st-200k-r2-fit  # 8 layers, d_model 48, 4 heads, d_ff 144; residual head, level/scale and in-context-fit inputs
  lr: 0.003               # chosen on validation windows (perf/ablate_recipe.py --size st; docs/recipe.md)
  steps: 400              # a step budget: the data is cycled, so it does not shrink with the pool
  epochs: null
  batch_size: 16          # the same steps and batch as fm-ft gets in every step-budgeted protocol
  warmup_frac: 0.05       # warm-up = 5 % of the planned steps
  min_lr_ratio: 0.1       # cosine decay to 0.1 × lr
  weight_decay: 0.05
  state_noise: 0.0
  huber_delta: null       # MSE ...
  loss_units: data        # ... in the pool-standardized units of the benchmark's nmse
  val_metric: mse         # validation and the kept weights on the benchmark's MSE
  seq_len: 64
  ctx_min: 32             # the protocol's context
  ctx_max: 32
  val_every: 50
  patience: null          # the whole schedule runs; the best validation weights are kept
  precision: auto
