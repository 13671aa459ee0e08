# How `fm-ft-control` is built: dynfm.models.get("fm-ft-control", **options) — fm-pre-control's
# weights, fine-tuned by fit() with exactly fm-ft-r1's settings (the first recipe), so the two
# differ only in pretraining.
model: fm-ft-control
kind: fine-tuned
options:
  lr: 0.0001
  epochs: 10.0
  steps: 3000
  batch_size: 64
  warmup_steps: 50
  weight_decay: 0.01
  state_noise: 0.05
  patience: 5
  val_every: 100
  precision: auto
