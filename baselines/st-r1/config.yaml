# How `st-r1` is built (the first recipe, what `st` was before 2026-12-15): dynfm.models.get("st-r1", **options) — st-200k trained from scratch by fit().
model: st-r1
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
