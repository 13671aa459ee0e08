"""The foundation models: released pretrained weights, zero-shot (``fm-pre*``) or fine-tuned (``fm-ft*``).

Two recipes (docs/recipe.md), each under names of its own:

* ``fm-pre`` and ``fm-ft``: the second recipe. ``fm-pre`` loads the released checkpoint
  (``baselines/fm-pre/``: the ``fm-3.4m-r2`` network, residual head and level/scale inputs);
  ``fit`` does nothing. ``fm-ft`` loads the same checkpoint, then ``fit`` fine-tunes it on the
  task's training subset with ``R2_FINETUNE`` (a step budget, the benchmark's MSE as loss and
  selection, in the training pool's units).
* ``fm-pre-r1`` and ``fm-ft-r1``: the first recipe, as released before December 2026 (and
  named ``fm-pre`` / ``fm-ft`` until 2026-12-15): the ``fm-3.4m`` weights of
  ``baselines/fm-pre-r1/``, fine-tuned with a lower learning rate for a few epochs, Gaussian
  state noise and early stopping on validation.
* ``fm-pre-control`` and ``fm-ft-control`` are the first recipe's two with the weights of
  ``baselines/fm-pre-control/`` (pretraining continued on ``rkhs-control``, whose vector fields
  take an input u) — beyond the paper, to ask whether controlled pretraining data helps.
* ``fm-pre-mech`` and ``fm-ft-mech``: the second recipe's network pretrained on ``rkhs-mech``
  (``baselines/fm-pre-mech/``), fine-tuned with the second recipe (docs/recipe.md);
  ``fm-pre-mech-bounded`` is the same weights zero-shot with the in-context fit's rollout bounded.

A class's ``release`` names the folder of its weights (`dynfm.networks.model_folder.default_checkpoint_dir`).
A missing checkpoint is an error that says how to make one — never silently random weights.
"""

from __future__ import annotations

from typing import Any

from dynfm.data.trajectory import TrajectorySet
from dynfm.models.transformer_predictor import R2_TRAINING, TransformerPredictor
from dynfm.networks.model_folder import load_pretrained
from dynfm.networks.transformer import DynTransformer, TransformerConfig

# Fine-tuning of the second recipe (docs/recipe.md): a step budget that does not shrink with the
# training set, warm-up 5 % of it, the benchmark's MSE as loss (pool-standardized units) and as
# validation (dataset units), the protocol's context, best-validation weights. The values are the
# fm-size grid's (perf/ablate_recipe.py --size fm --steps 400 --batch-size 16 --val-every 50,
# docs/recipe.md): with the in-context fit grown on (`FMFinetuned.grow_default`), lr 3e-3 has the
# lowest rank sum over the four paper datasets' validation MSE; state noise 0.05 as in that grid;
# 400 × 16 is the budget of the step-budgeted protocols, the same as st's.
R2_FINETUNE: dict[str, Any] = {**R2_TRAINING, "lr": 3e-3, "weight_decay": 0.01, "state_noise": 0.05, "val_context": 32}


class FMPretrainedR1(TransformerPredictor):
    """``fm-pre-r1``: the first recipe's pretrained foundation model, zero-shot (``fit`` does nothing)."""

    name = "fm-pre-r1"
    kind = "zero-shot"
    zero_shot = True
    published = True
    network_preset = None  # zero-shot: no training step to plan
    pretraining_data = ["rkhs-pretrain"]
    release = "fm-pre-r1"  # which baselines/<release>/ holds the weights
    # inference options set on the released network's config (e.g. the fit's bound); {}: none
    config_overrides: dict[str, Any] = {}

    def __init__(self, checkpoint: str | None = None, **kw: Any) -> None:
        model, meta = load_pretrained(checkpoint, self.release)
        if self.config_overrides:
            model.cfg = TransformerConfig(**{**model.cfg.to_dict(), **self.config_overrides})
        self.checkpoint_info = meta.get("info", {})
        # provenance: the harness stores it in every results record of this model
        self.checkpoint_sha256 = (meta.get("weights") or {}).get("sha256")
        super().__init__(model, **kw)

    def fit(self, train: TrajectorySet, val: TrajectorySet, *, seed: int) -> None:
        """Zero-shot: the pretrained weights are used as they are."""


class FMFinetunedR1(TransformerPredictor):
    """``fm-ft-r1``: ``fm-pre-r1`` fine-tuned on the task's training subset with the first recipe."""

    name = "fm-ft-r1"
    kind = "fine-tuned"
    published = True
    pretraining_data = ["rkhs-pretrain"]
    release = "fm-pre-r1"
    network_preset = "fm-3.4m"  # the network of the released weights
    # architecture options grown onto the released weights before fine-tuning (None: none)
    grow_default: dict[str, Any] | None = None
    train_defaults = {
        "lr": 1e-4,
        "epochs": 10.0,
        "steps": 3000,
        "batch_size": 64,
        "warmup_steps": 50,
        "min_lr_ratio": 0.1,
        "weight_decay": 0.01,
        "state_noise": 0.05,
        "val_every": 100,
        "patience": 5,
        "ckpt_every": 10**9,
        "precision": "auto",
    }

    def __init__(
        self,
        checkpoint: str | None = None,
        *,
        predict_batch_size: int = 256,
        device: str = "cpu",
        predict_precision: str = "fp32",
        compile_model: bool = False,
        jit_model: bool = False,
        out_dir: str | None = None,
        verbose: bool = False,
        standardize: bool | None = None,
        decode: str = "direct",
        grow: dict[str, Any] | None = None,
        scaler_stats: str = "pool",
        **train_kwargs: Any,
    ) -> None:
        grow = self.grow_default if grow is None else grow
        model, meta = load_pretrained(checkpoint, self.release)
        self.checkpoint_info = meta.get("info", {})
        self.checkpoint_sha256 = (meta.get("weights") or {}).get("sha256")  # the weights fine-tuning starts from
        if grow:
            # Architecture options switched on before fine-tuning (e.g. {"context_fit": True}): the
            # released network grown by `load_grown`, its new input columns at zero, so step 0
            # computes what the released weights do and fine-tuning learns to read the new inputs.
            grown = DynTransformer(TransformerConfig(**{**model.cfg.to_dict(), **grow}))
            grown.load_grown(model.state_dict(), model.cfg)
            model = grown
        self.grow = dict(grow or {})
        self._pretrained = {k: v.detach().clone() for k, v in model.state_dict().items()}
        super().__init__(
            model,
            predict_batch_size=predict_batch_size,
            device=device,
            predict_precision=predict_precision,
            compile_model=compile_model,
            jit_model=jit_model,
            train_kwargs=train_kwargs,
            out_dir=out_dir,
            verbose=verbose,
            standardize=self.standardize_default if standardize is None else standardize,
            decode=decode,
            scaler_stats=scaler_stats,
        )

    def fit(self, train: TrajectorySet, val: TrajectorySet, *, seed: int) -> None:
        """Every fit starts again from the pretrained weights, so repeats are independent."""
        self.model.load_state_dict(self._pretrained)
        self._train(train, val, seed)


class FMPretrained(FMPretrainedR1):
    """``fm-pre``: the second recipe's pretrained foundation model, zero-shot.

    The ``fm-3.4m-r2`` network (residual head, level/scale inputs) grown from the first recipe's
    weights and pretrained further on ``rkhs-pretrain``; its card in ``baselines/fm-pre/`` gives
    every stage.
    """

    name = "fm-pre"
    release = "fm-pre"


class FMFinetuned(FMFinetunedR1):
    """``fm-ft``: ``fm-pre`` fine-tuned with the second recipe (``R2_FINETUNE``)."""

    name = "fm-ft"
    release = "fm-pre"
    network_preset = "fm-3.4m-r2-fit"  # the released fm-3.4m-r2 weights, grown with the in-context fit
    # The fm-size grid (docs/recipe.md): the in-context fit grown onto fm-pre at fine-tuning, at lr
    # 3e-3, had the lowest rank sum over the four paper datasets' validation windows.
    grow_default = {"context_fit": True}
    train_defaults = dict(R2_FINETUNE)
    standardize_default = True


class FMPretrainedControl(FMPretrainedR1):
    """``fm-pre-control``: pretraining continued on ``rkhs-control`` (inputs u ≠ 0), zero-shot; first recipe."""

    name = "fm-pre-control"
    pretraining_data = ["rkhs-pretrain", "rkhs-control"]
    release = "fm-pre-control"


class FMFinetunedControl(FMFinetunedR1):
    """``fm-ft-control``: ``fm-pre-control`` fine-tuned on the task, exactly as ``fm-ft-r1`` is."""

    name = "fm-ft-control"
    pretraining_data = ["rkhs-pretrain", "rkhs-control"]
    release = "fm-pre-control"


class FMPretrainedMech(FMPretrained):
    """``fm-pre-mech``: pretrained on ``rkhs-mech`` (second-order fields with inputs), zero-shot.

    The second recipe's network (residual head, level/scale inputs), grown from the first
    recipe's weights (``baselines/fm-pre-r1``) and pretrained further on the mechanical corpus;
    its card in ``baselines/fm-pre-mech/`` gives every stage.
    """

    name = "fm-pre-mech"
    pretraining_data = ["rkhs-pretrain", "rkhs-mech"]
    release = "fm-pre-mech"


class FMPretrainedMechBounded(FMPretrainedMech):
    """``fm-pre-mech-bounded``: ``fm-pre-mech``'s weights, zero-shot, with the in-context fit bounded.

    In every window whose inputs vary, the fit's rollout is clipped to ±3 context stds (instead of
    ±20): on the feedback-controlled rigs a confounded fit diverges in the horizon and leads the
    network with it. The bound and its scope were chosen on validation windows (docs/recipe.md,
    "A bounded fit"); the weights are ``baselines/fm-pre-mech/``'s, unchanged.
    """

    name = "fm-pre-mech-bounded"
    config_overrides = {"fit_clamp": 3.0, "fit_clamp_forced_only": True}


class FMFinetunedMech(FMFinetuned):
    """``fm-ft-mech``: ``fm-pre-mech`` fine-tuned with the second recipe (``R2_FINETUNE``), as ``fm-ft`` is."""

    name = "fm-ft-mech"
    pretraining_data = ["rkhs-pretrain", "rkhs-mech"]
    release = "fm-pre-mech"
