# How `chronos-2` is built: dynfm.models.get("chronos-2", **options). Needs the extra [chronos]
# (chronos-forecasting) and Chronos-2's weights in a local folder ($DYNFM_CHRONOS2 or weights).
model: chronos-2
kind: zero-shot
options:
  weights: null      # the folder of amazon/chronos-2 (config.json + model.safetensors); null: $DYNFM_CHRONOS2
  batch_size: 256    # windows per call of Chronos2Pipeline.predict
  device: cpu
