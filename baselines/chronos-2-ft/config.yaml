# How `chronos-2-ft` is built: dynfm.models.get("chronos-2-ft", **options). Needs the extra [chronos]
# and Chronos-2's weights in a local folder ($DYNFM_CHRONOS2 or weights).
model: chronos-2-ft
kind: fine-tuned
options:
  weights: null          # the folder of amazon/chronos-2; null: $DYNFM_CHRONOS2
  steps: 400             # optimizer steps of Chronos2Pipeline.fit (the step budget of the fine-tuned transformers)
  lr: 0.00001            # the library's recommended order for full fine-tuning (its default is 1e-6)
  train_batch_size: 64   # series per step
  horizon: 32            # the prediction length it is fine-tuned for
  batch_size: 256        # windows per predict call
  device: cpu
