"""``st``: the paper's small transformer (``st-200k``), trained from scratch by ``fit``.

The same network family and predict path as the foundation models (`dynfm.models.transformer_predictor`),
but fresh weights for every fit and no pretraining.
"""

from __future__ import annotations

from typing import Any

import torch

from dynfm.data.trajectory import TrajectorySet
from dynfm.models.transformer_predictor import TransformerPredictor
from dynfm.networks.transformer import DynTransformer, preset


class SmallTransformer(TransformerPredictor):
    """``st``: the paper's small transformer (``st-200k``), trained from scratch on the task."""

    name = "st"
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
        config: str = "st-200k",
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
        **train_kwargs: Any,
    ) -> None:
        torch.manual_seed(seed)
        self._config_name = config
        self._overrides = dict(model_overrides or {})
        super().__init__(
            DynTransformer(preset(config, **self._overrides)),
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
        )

    def fit(self, train: TrajectorySet, val: TrajectorySet, *, seed: int) -> None:
        """Fresh weights from ``seed`` (a repeat differs in init and data), then train."""
        torch.manual_seed(seed)
        self.model = DynTransformer(preset(self._config_name, **self._overrides)).to(self.device)
        self._train(train, val, seed)
