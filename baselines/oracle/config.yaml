# How `oracle` is built: dynfm.models.get("oracle"). No options, no training; needs params per window.
model: oracle
kind: reference
options: {}
