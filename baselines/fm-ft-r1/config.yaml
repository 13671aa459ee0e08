# How `fm-ft-r1` is built (the first recipe; named fm-ft until 2026-12-15):
# dynfm.models.get("fm-ft-r1", **options) — fm-pre-r1's weights, fine-tuned by fit().
model: fm-ft-r1
kind: fine-tuned
options:
  lr: 0.0001              # 10x below pretraining
  epochs: 10.0            # few passes ...
  steps: 3000             # ... at most this many steps
  batch_size: 64
  warmup_steps: 50
  weight_decay: 0.01
  state_noise: 0.05       # Gaussian noise on input states, in context-normalized units
  patience: 5             # early stopping on the validation horizon loss; best weights restored
  val_every: 100
  precision: auto
