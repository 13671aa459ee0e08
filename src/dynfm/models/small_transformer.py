"""The paper's small transformer, trained from scratch by ``fit``: ``st`` and ``st-r1``.

The same network family and predict path as the foundation models (`dynfm.models.transformer_predictor`),
but fresh weights for every fit and no pretraining.

* ``st``: the second recipe (docs/recipe.md): ``st-200k-r2-fit`` (residual head, level/scale inputs,
  the in-context least-squares fit as an input),
  trained like ``fm-ft`` fine-tunes — a step budget, warm-up 5 % of it, the benchmark's MSE in the
  training pool's units as loss and as validation, the protocol's context, best-validation weights.
* ``st-r1``: the first recipe (what ``st`` was before 2026-12-15): ``st-200k``, epochs with early
  stopping, Huber in context units.
"""

from __future__ import annotations

from typing import Any

import torch

from dynfm.data.trajectory import TrajectorySet
from dynfm.models.transformer_predictor import R2_TRAINING, TransformerPredictor
from dynfm.networks.transformer import DynTransformer, preset

# The second recipe's training of st: the st-size grid's best (perf/ablate_recipe.py --size st --steps 400
# --batch-size 16, variant `r2-fit-lr3e-3`, docs/recipe.md): the lowest validation MSE on three of the
# four paper datasets and second on cartpole-hw, at the step-budgeted protocols' budget.
ST_R2_TRAIN: dict[str, Any] = {**R2_TRAINING, "lr": 3e-3, "weight_decay": 0.05, "state_noise": 0.0}


class SmallTransformerR1(TransformerPredictor):
    """``st-r1``: the paper's small transformer (``st-200k``) with the first recipe's training."""

    name = "st-r1"
    kind = "from-scratch"
    network_preset = "st-200k"
    published = True
    train_defaults = {
        "lr": 1e-3,
        "epochs": 50.0,
        "steps": 5000,
        "batch_size": 64,
        "warmup_steps": 100,
        "min_lr_ratio": 0.1,
        "weight_decay": 0.05,
        "state_noise": 0.0,
        "val_every": 100,
        "patience": 5,
        "ckpt_every": 10**9,
        "precision": "auto",
    }

    def __init__(
        self,
        config: str | None = None,
        *,
        seed: int = 0,
        predict_batch_size: int = 256,
        device: str = "cpu",
        predict_precision: str = "fp32",
        compile_model: bool = False,
        jit_model: bool = False,
        out_dir: str | None = None,
        verbose: bool = False,
        model_overrides: dict[str, Any] | None = None,
        standardize: bool | None = None,
        decode: str = "direct",
        scaler_stats: str = "pool",
        **train_kwargs: Any,
    ) -> None:
        torch.manual_seed(seed)
        self._config_name = config or self.network_preset
        self._overrides = dict(model_overrides or {})
        super().__init__(
            DynTransformer(preset(self._config_name, **self._overrides)),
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
        """Fresh weights from ``seed`` (a repeat differs in init and data), then train."""
        torch.manual_seed(seed)
        self.model = DynTransformer(preset(self._config_name, **self._overrides)).to(self.device)
        self._train(train, val, seed)


class SmallTransformer(SmallTransformerR1):
    """``st``: the paper's small transformer with the second recipe (``st-200k-r2-fit``, ``ST_R2_TRAIN``)."""

    name = "st"
    network_preset = "st-200k-r2-fit"
    train_defaults = dict(ST_R2_TRAIN)
    standardize_default = True
