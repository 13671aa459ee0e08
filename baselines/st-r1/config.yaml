# How `st` is built: dynfm.models.get("st", **options) — st-200k trained from scratch by fit().
model: st
kind: from-scratch
options:
  config: st-200k         # 8 layers, d_model 48, 4 heads, d_ff 144: 197,408 parameters
  lr: 0.001
  epochs: 50.0            # passes over the training trajectories ...
  steps: 5000             # ... at most this many AdamW steps
  batch_size: 64
  warmup_steps: 100
  weight_decay: 0.05
  patience: 5             # early stopping: validations (every val_every steps) without improvement
  val_every: 100
  precision: auto         # bf16 autocast where the CPU/GPU has native bf16
