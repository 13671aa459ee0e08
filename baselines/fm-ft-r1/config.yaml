# How `fm-ft` is built: dynfm.models.get("fm-ft", **options) — fm-pre's weights, fine-tuned by fit().
model: fm-ft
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
