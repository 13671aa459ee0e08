# How `context-lr` is built: dynfm.models.get("context-lr"). No options that change a prediction, no training.
model: context-lr
kind: reference
options: {}
