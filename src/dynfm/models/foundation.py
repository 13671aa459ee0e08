"""The transformer predictors: ``fm-pre`` (pretrained, zero-shot), ``fm-ft`` (fine-tuned), ``st``.

All three wrap :class:`~dynfm.models.transformer.DynTransformer` and predict the same way (one
forward pass over ``{(x, u)_0..c-1, (0, u)_c..c+m-1}``); they differ in where the weights come from:

* ``fm-pre`` loads the released checkpoint (``baselines/fm-pre/``); ``fit`` does nothing.
* ``fm-ft`` loads the same checkpoint, then ``fit`` fine-tunes it on the task's training subset
  (lower learning rate, few epochs, Gaussian state noise, early stopping on validation).
* ``st`` is the paper's small transformer (``st-200k``) trained from scratch by ``fit``.
* ``fm-pre-control`` and ``fm-ft-control`` are the same two with the weights of
  ``baselines/fm-pre-control/`` (pretraining continued on ``rkhs-control``, whose vector fields
  take an input u) — beyond the paper, to ask whether controlled pretraining data helps.

A missing checkpoint is an error that says how to make one — never silently random weights.
"""

from __future__ import annotations

import os
from dataclasses import fields
from pathlib import Path
from typing import Any

import numpy as np
import torch

from dynfm.data.trajectory import TrajectorySet
from dynfm.models.base import check_predict_inputs
from dynfm.models.transformer import (
    DynTransformer,
    TransformerConfig,
    forecast,
    forecast_autoregressive,
    preset,
)

FM_PRE_ENV = "DYNFM_FM_PRE"
# fp32: exact; bf16: autocast; int8: dynamic quantization of the linear layers (CPU), the
# lowest batch-1 latency (benchmarks/bench_models.py prints its latency and its MSE change)
PREDICT_PRECISIONS = ("fp32", "bf16", "int8")
# "direct": the whole horizon from one forward pass (the paper's); "autoregressive": one state at a
# time from a sliding window of the last c states, each prediction fed back
DECODES = ("direct", "autoregressive")
# released pretrained weights -> the environment variable that points elsewhere
RELEASE_ENV = {
    "fm-pre": FM_PRE_ENV,
    "fm-pre-control": "DYNFM_FM_PRE_CONTROL",
    "fm-pre-mech": "DYNFM_FM_PRE_MECH",
}

# Fine-tuning of the second recipe (docs/recipe.md): a step budget that does not shrink with the
# training set, warm-up 5 % of it, the benchmark's MSE as loss (pool-standardized units) and as
# validation (dataset units), the protocol's context, best-validation weights.
R2_FINETUNE: dict[str, Any] = {
    "lr": 3e-4,
    "steps": 500,
    "epochs": None,
    "batch_size": 32,
    "warmup_frac": 0.05,
    "min_lr_ratio": 0.1,
    "weight_decay": 0.01,
    "state_noise": 0.0,
    "huber_delta": None,
    "loss_units": "data",
    "val_metric": "mse",
    "seq_len": 64,
    "ctx_min": 32,
    "ctx_max": 32,
    "val_context": 32,
    "val_every": 50,
    "patience": None,
    "ckpt_every": 10**9,
    "precision": "auto",
}


def default_checkpoint_dir(release: str = "fm-pre") -> Path:
    """Where a released model's weights are: ``$DYNFM_FM_PRE[_CONTROL]``, else ``baselines/<release>``."""
    if release not in RELEASE_ENV:
        raise KeyError(f"unknown released checkpoint {release!r}; known: {', '.join(RELEASE_ENV)}")
    env = os.environ.get(RELEASE_ENV[release])
    if env:
        return Path(env)
    return Path(__file__).resolve().parents[3] / "baselines" / release


def default_fm_pre_dir() -> Path:
    """Where ``fm-pre`` looks for its weights: ``$DYNFM_FM_PRE``, else the checkout's ``baselines/fm-pre``."""
    return default_checkpoint_dir("fm-pre")


def _train_config_fields() -> set[str]:
    from dynfm.training.trainer import TrainConfig

    return {f.name for f in fields(TrainConfig)}


class PoolScaler:
    """Per-dimension standardization by a training pool's statistics (the benchmark's ``nmse`` units).

    The second recipe fine-tunes and predicts in these units, so that the loss weighs every state
    dimension as ``nmse`` does and the context's level and scale mean the same on every dataset.
    Identity (``None`` statistics) until :meth:`fit` sees a pool.
    """

    def __init__(self) -> None:
        self.x_mean: np.ndarray | None = None
        self.x_std: np.ndarray | None = None
        self.u_mean: np.ndarray | None = None
        self.u_std: np.ndarray | None = None

    @staticmethod
    def _std(v: list[float] | np.ndarray) -> np.ndarray:
        s = np.asarray(v, dtype=np.float32)
        return np.where(s > 1e-8, s, 1.0).astype(np.float32)

    def fit(self, ts: TrajectorySet) -> None:
        st = ts.stats or {}
        if not st:
            from dynfm.data.trajectory import compute_stats

            st = compute_stats(ts.x, ts.u)
        self.x_mean = np.asarray(st["x_mean"], np.float32)
        self.x_std = self._std(st["x_std"])
        self.u_mean = np.asarray(st["u_mean"], np.float32)
        self.u_std = self._std(st["u_std"])

    @property
    def active(self) -> bool:
        return self.x_std is not None

    def x(self, x: np.ndarray) -> np.ndarray:
        return x if self.x_std is None else ((x - self.x_mean) / self.x_std).astype(np.float32)

    def u(self, u: np.ndarray) -> np.ndarray:
        return u if self.u_std is None else ((u - self.u_mean) / self.u_std).astype(np.float32)

    def x_back(self, x: np.ndarray) -> np.ndarray:
        return x if self.x_std is None else (x * self.x_std + self.x_mean).astype(np.float32)

    def apply(self, ts: TrajectorySet) -> TrajectorySet:
        """A copy of ``ts`` in pool units (``extra`` columns, e.g. a mixed corpus's ``d_x``, kept)."""
        out = TrajectorySet(
            x=self.x(ts.x), u=self.u(ts.u), dt=ts.dt, ids=ts.ids, params=ts.params, meta=dict(ts.meta), extra=ts.extra
        )
        return out


class _ShapeCachedNet:
    """Calls the predictor's traced network for the shape of the features it is given."""

    def __init__(self, owner: TransformerPredictor) -> None:
        self.owner = owner

    def __call__(self, feats: torch.Tensor) -> torch.Tensor:
        return self.owner._jit_net(feats)(feats)


class TransformerPredictor:
    """Shared predict path of the three transformer predictors."""

    name = "transformer"
    kind = "from-scratch"
    # fit() defaults (overridable by keyword); see baselines/<name>/config.yaml
    train_defaults: dict[str, Any] = {}
    standardize_default = False  # the second recipe fits in the training pool's units

    def __init__(
        self,
        model: DynTransformer,
        *,
        batch_size: int = 256,
        device: str = "cpu",
        predict_precision: str = "fp32",
        compile_model: bool = False,
        jit_model: bool = False,
        train_kwargs: dict[str, Any] | None = None,
        out_dir: str | None = None,
        verbose: bool = False,
        standardize: bool = False,
        decode: str = "direct",
    ) -> None:
        known = _train_config_fields()
        if decode not in DECODES:
            raise ValueError(f"{self.name}: decode must be one of {', '.join(DECODES)}, got {decode!r}")
        self.decode = decode
        unknown = sorted(set(train_kwargs or {}) - known)
        if unknown:
            raise ValueError(f"{self.name}: unknown training options {unknown}; known: {sorted(known)}")
        if predict_precision not in PREDICT_PRECISIONS:
            raise ValueError(
                f"{self.name}: predict_precision must be one of {', '.join(PREDICT_PRECISIONS)}, "
                f"got {predict_precision!r}"
            )
        if predict_precision == "int8" and torch.device(device).type != "cpu":
            raise ValueError(f"{self.name}: predict_precision='int8' (dynamic quantization) runs on CPU only")
        self.model = model.to(device).eval()
        self.cfg: TransformerConfig = model.cfg
        self.batch_size = int(batch_size)
        self.device = torch.device(device)
        self.predict_precision = predict_precision  # inference; `precision` is the training option
        # torch.compile of the forward (inductor): ~20 s once, then the fastest batch-1 latency.
        self.compile_model = bool(compile_model)
        self._compiled: Any = None
        # torch.jit.trace + freeze of the network per input shape (~1 s once): most of compile's
        # batch-1 gain without inductor; fp32 only. Invalidated by fit (the weights change).
        self.jit_model = bool(jit_model)
        self._traced: dict[tuple[int, ...], Any] = {}
        # int8: a dynamically quantized copy of the network (weights int8, activations quantized
        # per call) for the lowest CPU latency; made on first use, dropped by fit.
        self._quantized: torch.nn.Module | None = None
        self.train_kwargs = {**self.train_defaults, **(train_kwargs or {})}
        self.out_dir = out_dir
        self.verbose = verbose
        self.n_params = model.n_params
        self.last_fit: Any = None
        # standardize: fit and predict in the training pool's units (the second recipe)
        self.standardize = bool(standardize)
        self.scaler = PoolScaler()

    # -------------------------------------------------------------- fit
    def _train(self, train: TrajectorySet, val: TrajectorySet, seed: int) -> None:
        from dynfm.training.trainer import TrainConfig
        from dynfm.training.trainer import train as run_training

        self._traced.clear()  # traced copies hold the old weights as constants
        self._quantized = None
        self.scaler = PoolScaler()
        if len(train) == 0:
            return
        cfg = TrainConfig(**{**self.train_kwargs, "seed": int(seed)})
        val_scale = None
        if self.standardize:
            self.scaler.fit(train)
            train = self.scaler.apply(train)
            val = self.scaler.apply(val) if val is not None and len(val) else val
            val_scale = self.scaler.x_std  # validation MSE in the dataset's own units
        torch.manual_seed(seed)
        self.last_fit = run_training(
            self.model,
            train,
            val if val is not None and len(val) else None,
            cfg,
            out_dir=self.out_dir,
            resume=False,
            log=print if self.verbose else None,
            val_scale=val_scale,
        )
        self.model.eval()

    def fit_info(self) -> dict[str, Any] | None:
        """What the last fit ran, for the results record: steps planned and run, peak lr, the stop."""
        r = self.last_fit
        if r is None:
            return None
        return {
            "steps_planned": int(r.steps_planned),
            "steps": int(r.steps),
            "warmup_steps": int(r.warmup_steps),
            "peak_lr": float(r.peak_lr),
            "stopped_by": r.stopped_by,
            "best_step": r.best_step,
            "best_val": None if r.best_val is None else float(r.best_val),
            "train_seconds": round(float(r.wall_seconds), 2),
            "tokens": int(r.tokens),
        }

    def fit(self, train: TrajectorySet, val: TrajectorySet, *, seed: int) -> None:
        self._train(train, val, seed)

    # -------------------------------------------------------------- predict
    def _inference_net(self) -> torch.nn.Module:
        """The module that maps features to outputs at ``predict_precision``."""
        if self.predict_precision != "int8":
            return self.model
        if self._quantized is None:
            import copy
            import warnings

            with warnings.catch_warnings():  # torch.ao.quantization's deprecation notice
                warnings.simplefilter("ignore")
                from torch.ao.quantization import quantize_dynamic

                self._quantized = quantize_dynamic(copy.deepcopy(self.model).eval(), {torch.nn.Linear}, torch.qint8)
        return self._quantized

    def _jit_net(self, feats: torch.Tensor) -> Any:
        key = tuple(feats.shape)
        if key not in self._traced:
            import warnings

            # torch.jit is deprecated in favour of torch.compile, but it is still the fastest batch-1
            # path on CPU that needs no 20 s inductor compile (benchmarks/bench_models.py compares).
            with torch.no_grad(), warnings.catch_warnings():
                warnings.simplefilter("ignore")
                net = self._inference_net()
                traced = torch.jit.freeze(torch.jit.trace(net, (feats,), check_trace=False).eval())
                # oneDNN prepacking (optimize_for_inference) is for float linears; int8 keeps fbgemm's
                self._traced[key] = traced if net is not self.model else torch.jit.optimize_for_inference(traced)
        return self._traced[key]

    def _forecast_fn(self) -> Any:
        if self.decode == "autoregressive":
            return forecast_autoregressive
        if self.jit_model and self.predict_precision in ("fp32", "int8"):

            def call(model: Any, x: torch.Tensor, u: torch.Tensor, uf: torch.Tensor) -> torch.Tensor:
                return forecast(model, x, u, uf, net=_ShapeCachedNet(self))

            return call
        if self.predict_precision == "int8":

            def call_q(model: Any, x: torch.Tensor, u: torch.Tensor, uf: torch.Tensor) -> torch.Tensor:
                return forecast(model, x, u, uf, net=self._inference_net())

            return call_q
        if not self.compile_model:
            return forecast
        if self._compiled is None:
            compiled = torch.compile(forecast)

            def call(*args: Any) -> torch.Tensor:
                # freezing: the weights become constants prepacked for oneDNN (the batch-1 win on CPU);
                # it applies when a graph is compiled, i.e. on the first call of each input shape.
                import torch._inductor.config as inductor_config

                with inductor_config.patch(freezing=True):
                    return compiled(*args)

            self._compiled = call
        return self._compiled

    def predict(self, x_ctx: np.ndarray, u_ctx: np.ndarray, u_future: np.ndarray) -> np.ndarray:
        """One forward pass per batch of windows; any ``d_x <= max_dx``, ``d_u <= max_du``."""
        x, u, uf = check_predict_inputs(x_ctx, u_ctx, u_future, max_dx=self.cfg.max_dx, max_du=self.cfg.max_du)
        if x.shape[1] < 1:
            raise ValueError(f"predict: the context must have at least one step, got c = {x.shape[1]}")
        if uf.shape[1] < 1:
            raise ValueError(f"predict: the horizon must have at least one step, got m = {uf.shape[1]}")
        out = np.empty((x.shape[0], uf.shape[1], x.shape[2]), dtype=np.float32)
        if self.model.training:  # eval() walks all 170 submodules: a visible cost at batch 1
            self.model.eval()
        with (
            torch.inference_mode(),
            torch.autocast(self.device.type, dtype=torch.bfloat16, enabled=self.predict_precision == "bf16"),
        ):
            if self.scaler.active:
                x, u, uf = self.scaler.x(x), self.scaler.u(u), self.scaler.u(uf)
            for s in range(0, x.shape[0], self.batch_size):
                e = min(x.shape[0], s + self.batch_size)
                pred = self._forecast_fn()(
                    self.model,
                    torch.from_numpy(np.ascontiguousarray(x[s:e])).to(self.device),
                    torch.from_numpy(np.ascontiguousarray(u[s:e])).to(self.device),
                    torch.from_numpy(np.ascontiguousarray(uf[s:e])).to(self.device),
                )
                out[s:e] = pred.float().cpu().numpy()
            if self.scaler.active:
                out = self.scaler.x_back(out)
        if not np.all(np.isfinite(out)):
            raise RuntimeError(f"{self.name}: the model produced NaN/inf predictions")
        return out


def load_pretrained(
    checkpoint: str | os.PathLike | None = None, release: str = "fm-pre"
) -> tuple[DynTransformer, dict[str, Any]]:
    """A released pretrained model (default ``fm-pre``); a clear error if its files are missing or bad."""
    from dynfm.training import checkpoint as ckpt

    folder = Path(checkpoint) if checkpoint is not None else default_checkpoint_dir(release)
    if folder.is_file():  # a path to model.safetensors: its folder holds config.json
        folder = folder.parent
    if not (folder / ckpt.CONFIG_FILE).is_file() or not (folder / ckpt.MODEL_FILE).is_file():
        raise FileNotFoundError(
            f"{release}: no pretrained checkpoint in {folder} (expected {ckpt.MODEL_FILE} and {ckpt.CONFIG_FILE}). "
            f"Create one with `dynfm train pretrain --out {folder}`, or point checkpoint= / "
            f"${RELEASE_ENV.get(release, FM_PRE_ENV)} at a folder that has them; {release} never runs with "
            "random weights."
        )
    meta = ckpt.read_config(folder)
    cfg = TransformerConfig.from_dict(meta.get("model_config") or {})
    model = DynTransformer(cfg)
    ckpt.load_model_state(folder, model, expected_config=cfg.to_dict())
    return model, meta


class FMPretrained(TransformerPredictor):
    """``fm-pre``: the pretrained foundation model, zero-shot (``fit`` does nothing)."""

    name = "fm-pre"
    kind = "zero-shot"
    zero_shot = True
    pretraining_data = ["rkhs-pretrain"]
    release = "fm-pre"  # which baselines/<release>/ holds the weights

    def __init__(self, checkpoint: str | None = None, **kw: Any) -> None:
        model, meta = load_pretrained(checkpoint, self.release)
        self.checkpoint_info = meta.get("info", {})
        # provenance: the harness stores it in every results record of this model
        self.checkpoint_sha256 = (meta.get("weights") or {}).get("sha256")
        super().__init__(model, **kw)

    def fit(self, train: TrajectorySet, val: TrajectorySet, *, seed: int) -> None:
        """Zero-shot: the pretrained weights are used as they are."""


class FMFinetuned(TransformerPredictor):
    """``fm-ft``: ``fm-pre`` fine-tuned on the task's training subset."""

    name = "fm-ft"
    kind = "fine-tuned"
    pretraining_data = ["rkhs-pretrain"]
    release = "fm-pre"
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
        batch_size: int = 256,
        device: str = "cpu",
        predict_precision: str = "fp32",
        compile_model: bool = False,
        jit_model: bool = False,
        out_dir: str | None = None,
        verbose: bool = False,
        standardize: bool | None = None,
        decode: str = "direct",
        **train_kwargs: Any,
    ) -> None:
        model, meta = load_pretrained(checkpoint, self.release)
        self.checkpoint_info = meta.get("info", {})
        self.checkpoint_sha256 = (meta.get("weights") or {}).get("sha256")  # the weights fine-tuning starts from
        self._pretrained = {k: v.detach().clone() for k, v in model.state_dict().items()}
        super().__init__(
            model,
            batch_size=batch_size,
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
        """Every fit starts again from the pretrained weights, so repeats are independent."""
        self.model.load_state_dict(self._pretrained)
        self._train(train, val, seed)


class FMPretrainedControl(FMPretrained):
    """``fm-pre-control``: pretraining continued on ``rkhs-control`` (inputs u ≠ 0), zero-shot."""

    name = "fm-pre-control"
    pretraining_data = ["rkhs-pretrain", "rkhs-control"]
    release = "fm-pre-control"


class FMFinetunedControl(FMFinetuned):
    """``fm-ft-control``: ``fm-pre-control`` fine-tuned on the task, exactly as ``fm-ft`` is."""

    name = "fm-ft-control"
    pretraining_data = ["rkhs-pretrain", "rkhs-control"]
    release = "fm-pre-control"


class FMPretrainedMech(FMPretrained):
    """``fm-pre-mech``: pretrained on ``rkhs-mech`` (second-order fields with inputs), zero-shot.

    The second recipe's network (residual head, level/scale inputs), grown from the first
    recipe's ``fm-pre`` weights and pretrained further on the mechanical corpus; its card in
    ``baselines/fm-pre-mech/`` gives every stage.
    """

    name = "fm-pre-mech"
    pretraining_data = ["rkhs-pretrain", "rkhs-mech"]
    release = "fm-pre-mech"


class FMFinetunedMech(FMFinetuned):
    """``fm-ft-mech``: ``fm-pre-mech`` fine-tuned with the second recipe (``R2_FINETUNE``)."""

    name = "fm-ft-mech"
    pretraining_data = ["rkhs-pretrain", "rkhs-mech"]
    release = "fm-pre-mech"
    train_defaults = dict(R2_FINETUNE)
    standardize_default = True


class SmallTransformer(TransformerPredictor):
    """``st``: the paper's small transformer (``st-200k``), trained from scratch on the task."""

    name = "st"
    kind = "from-scratch"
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
        batch_size: int = 256,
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
            batch_size=batch_size,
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
