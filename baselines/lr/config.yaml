# How `lr` is built: dynfm.models.get("lr", **options). Read by dynfm.models.from_config.
model: lr
kind: from-scratch
options:
  window: 32        # (x, u) pairs per window; min(window, L - 1) at fit time
  ridge: auto       # auto: λ chosen on the validation split from RIDGE_GRID; 0: np.linalg.lstsq; > 0: fixed λ
