# How `fm-pre-mech-bounded` is built: dynfm.models.get("fm-pre-mech-bounded") loads fm-pre-mech's
# weights (baselines/fm-pre-mech/, or checkpoint= / $DYNFM_FM_PRE_MECH) and bounds the in-context
# fit's rollout at ±3 context stds in every window whose inputs vary (FMPretrainedMechBounded).
# Zero-shot: fit does nothing. No weights of its own.
model: fm-pre-mech-bounded
kind: zero-shot
options: {}
