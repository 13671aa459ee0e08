# How `gru` is built: dynfm.models.get("gru", **options). torch only (no extra needed).
model: gru
kind: from-scratch
options:
  hidden: 64          # GRU width (encoder and decoder)
  layers: 1
  lr: 0.002           # AdamW peak; warm-up 50 steps, then cosine decay to 0
  weight_decay: 0.0001
  batch_size: 64      # windows per step
  steps: 1000         # the step budget (optimizer steps)
  val_every: 100      # validation horizon loss on up to 512 windows; the best step's weights are kept
  context: 32
  horizon: 32
  grad_clip: 1.0
