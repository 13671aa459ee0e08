# How `lr-paper` is built: dynfm.models.get("lr-paper", **options). Read by dynfm.models.from_config.
model: lr-paper
kind: from-scratch
options:
  window: 32        # (x, u) pairs per window; min(window, L - 1) at fit time; plain least squares, no ridge
