# How `fnn-paper` is built: dynfm.models.get("fnn-paper", **options).
model: fnn-paper
kind: from-scratch
options:
  window: 32
  hidden: [128, 64, 32]   # the paper's layer widths, ReLU
  lr: 0.001               # Adam
  batch_size: 256
  max_epochs: 100
  steps_per_epoch: 500
  patience: 10            # early stopping on the validation one-step loss; best weights restored
  weight_decay: 0.0
