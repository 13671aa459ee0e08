# How `persistence` is built: dynfm.models.get("persistence"). No options, no training.
model: persistence
kind: reference
options: {}
