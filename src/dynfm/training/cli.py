"""``dynfm train pretrain`` and ``dynfm train finetune``.

Both run :func:`dynfm.training.trainer.train`; a rerun with the same ``--out`` resumes from the
last checkpoint. Data-parallel on several processes: ``torchrun --nproc_per_node N -m dynfm.cli
train pretrain …`` (gloo on CPU, nccl on GPU); rank 0 writes the checkpoints and logs.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

from dynfm.fileio import atomic_write_bytes
from dynfm.training.config import TrainConfig
from dynfm.training.synthetic import damped_oscillators

# torch and the modules built on it (the network, model folders, the trainer, the card, which reads
# model folders) and pyarrow (the data API) are imported inside the commands: `dynfm` registers
# every group's parser, and `dynfm datasets list` must not pay for torch.

DEFAULTS_PRETRAIN: dict[str, Any] = {
    "lr": 1e-3,
    "warmup_steps": 100,
    "batch_size": 64,
    "steps": 20000,
    "augment_scale": (0.5, 2.0),
    "augment_shift": (-1.0, 1.0),
    "state_noise": 0.0,
    "patience": None,
}
DEFAULTS_FINETUNE: dict[str, Any] = {
    "lr": 1e-4,
    "warmup_steps": 50,
    "batch_size": 64,
    "steps": 3000,
    "epochs": 10.0,
    "augment_scale": None,
    "augment_shift": None,
    "state_noise": 0.05,
    "patience": 5,
}


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--dataset", help="dataset id (e.g. rkhs-pretrain, cartpole-random-pink@v1)")
    p.add_argument("--preset", default=None, help="dataset build preset (e.g. small)")
    p.add_argument(
        "--synthetic",
        type=int,
        default=None,
        metavar="N",
        help="train on N generated damped-oscillator trajectories instead of a dataset (smoke runs)",
    )
    p.add_argument("--out", required=True, help="run folder: checkpoints/, best/, model.safetensors, loss.csv/png")
    p.add_argument("--steps", type=int, help="optimizer steps (upper bound with --epochs)")
    p.add_argument("--epochs", type=float, help="passes over the training trajectories")
    p.add_argument("--batch-size", type=int)
    p.add_argument("--lr", type=float)
    p.add_argument("--warmup-steps", type=int)
    p.add_argument("--weight-decay", type=float)
    p.add_argument("--grad-clip", type=float)
    p.add_argument("--mask-rate", type=float)
    p.add_argument("--state-noise", type=float, help="Gaussian input-state noise (normalized units)")
    p.add_argument("--patience", type=int, help="early stopping after this many validations without improvement")
    p.add_argument("--val-every", type=int)
    p.add_argument("--ckpt-every", type=int)
    p.add_argument("--log-every", type=int)
    p.add_argument("--max-seconds", type=float, help="wall-clock guard; stops cleanly with a checkpoint")
    p.add_argument("--warmup-frac", type=float, help="warm-up as a fraction of the planned steps")
    p.add_argument("--huber-delta", type=float, help="Huber threshold (in the loss units); 0 = plain MSE")
    p.add_argument("--loss-units", choices=["context", "data"], help="errors in context-normalized or data units")
    p.add_argument("--loss-positions", choices=["all", "horizon"], help="every position's targets or the horizon's")
    p.add_argument(
        "--val-metric", choices=["context", "mse"], help="validation: normalized horizon MSE or the benchmark's MSE"
    )
    p.add_argument("--ctx-min", type=int, help="shortest context drawn per training window")
    p.add_argument("--ctx-max", type=int, help="longest context drawn per training window")
    p.add_argument("--precision", choices=["auto", "bf16", "fp32"])
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=None, help="torch CPU threads per process")
    p.add_argument("--no-resume", action="store_true", help="refuse to continue an existing run folder")
    p.add_argument(
        "--release",
        default=None,
        metavar="DIR",
        help="also write the final model (model.safetensors + config.json + curves) to DIR",
    )
    p.add_argument("--release-dtype", choices=["bf16", "fp32"], default="fp32")


def register(subparsers: Any) -> None:
    pre = subparsers.add_parser(
        "pretrain",
        help="pretrain the foundation transformer (scale-and-shift augmentation)",
        description="Pretrain fm-3.4m (or another preset) on a synthetic corpus, e.g. rkhs-pretrain.",
    )
    _common(pre)
    pre.add_argument(
        "--model",
        default="fm-3.4m",
        help="transformer preset (dynfm.networks.transformer.PRESETS; a test keeps this list equal to it): "
        "fm-3.4m, st-200k (the first recipe), fm-3.4m-r2, st-200k-r2, fm-3.4m-r2-fit, st-200k-r2-fit "
        "(the second recipe's, docs/recipe.md); default fm-3.4m",
    )
    pre.add_argument("--augment-scale", type=float, nargs=2, metavar=("LO", "HI"))
    pre.add_argument("--augment-shift", type=float, nargs=2, metavar=("LO", "HI"))
    pre.add_argument("--no-augment", action="store_true")
    pre.add_argument("--augment-flip", action="store_true", help="random sign per state dimension and action")
    pre.add_argument("--augment-permute", action="store_true", help="random order of each row's state dimensions")
    pre.add_argument(
        "--val-input-flip",
        action="store_true",
        help="also validate with the horizon's inputs negated; logs true/flipped (1.0: the inputs are ignored)",
    )
    pre.add_argument(
        "--init-from",
        default=None,
        metavar="DIR",
        help="continue pretraining from the weights in DIR (model.safetensors + config.json) with a fresh "
        "optimizer and schedule; the run's card records DIR's budget. A rerun resumes --out first.",
    )
    pre.set_defaults(func=run_pretrain)

    card = subparsers.add_parser(
        "card",
        help="print (or write into a model card) the training budget a model folder records",
        description="The training-budget block of a model card, generated from FOLDER/config.json: every "
        "pretraining stage, its corpus, steps, tokens, wall and CPU time, the validation curve and commands.",
    )
    card.add_argument("folder", help="model folder (model.safetensors + config.json), e.g. baselines/fm-pre")
    card.add_argument("--readme", default=None, metavar="FILE", help="rewrite the card block of FILE instead")
    card.set_defaults(func=run_card)

    ft = subparsers.add_parser(
        "finetune",
        help="fine-tune a pretrained checkpoint on a dataset's training subset",
        description="Fine-tune from a checkpoint folder: lower LR, few epochs, state noise, early stopping.",
    )
    _common(ft)
    ft.add_argument("--checkpoint", required=True, help="model folder with model.safetensors + config.json")
    ft.add_argument("--fraction", type=float, default=None, help="protocol training subset (e.g. 0.02)")
    ft.add_argument("--repeat", type=int, default=0)
    ft.set_defaults(func=run_finetune)


def run_card(args: argparse.Namespace) -> int:
    from dynfm.training import card  # heavy: see the note at the imports

    if args.readme:
        changed = card.update_card(args.folder, args.readme)
        print(f"{args.readme}: {'updated' if changed else 'already up to date'}")
    else:
        print(card.render(args.folder), end="")
    return 0


def _train_config(args: argparse.Namespace, defaults: dict[str, Any]) -> Any:
    kw = dict(defaults)
    for name in (
        "steps",
        "epochs",
        "batch_size",
        "lr",
        "warmup_steps",
        "weight_decay",
        "grad_clip",
        "mask_rate",
        "state_noise",
        "patience",
        "val_every",
        "ckpt_every",
        "log_every",
        "max_seconds",
        "precision",
        "seed",
        "warmup_frac",
        "loss_units",
        "loss_positions",
        "val_metric",
        "ctx_min",
        "ctx_max",
    ):
        v = getattr(args, name, None)
        if v is not None:
            kw[name] = v
    if getattr(args, "huber_delta", None) is not None:
        kw["huber_delta"] = args.huber_delta if args.huber_delta > 0 else None
    if getattr(args, "augment_flip", False):
        kw["augment_flip"] = True
    if getattr(args, "augment_permute", False):
        kw["augment_permute"] = True
    if getattr(args, "val_input_flip", False):
        kw["val_input_flip"] = True
    if getattr(args, "no_augment", False):
        kw["augment_scale"] = kw["augment_shift"] = None
    for name in ("augment_scale", "augment_shift"):
        v = getattr(args, name, None)
        if v is not None:
            kw[name] = tuple(v)
    return TrainConfig(**kw)


def _load(args: argparse.Namespace, split: str, **kw: Any) -> Any:
    if args.synthetic:
        n = args.synthetic if split == "train" else max(16, args.synthetic // 10)
        return damped_oscillators(n, 64, d_x=4, mixed_dims=True, seed=args.seed * 7 + (split == "val"))
    if not args.dataset:
        raise ValueError("give --dataset ID (or --synthetic N for generated trajectories)")
    from dynfm.data.api import load_dataset  # heavy (pyarrow): see the note at the imports

    return load_dataset(args.dataset, split=split, preset=args.preset, **kw)


def _run(
    args: argparse.Namespace, model: Any, train_set: Any, val_set: Any, defaults: dict[str, Any], info: dict[str, Any]
) -> int:
    import torch  # heavy: see the note at the imports

    from dynfm.networks import model_folder
    from dynfm.training import checkpoint as ckpt
    from dynfm.training.trainer import dist_info, train

    cfg = _train_config(args, defaults)
    rank, world = dist_info()
    out = Path(args.out)
    if args.no_resume and ckpt.latest_checkpoint(out / "checkpoints") is not None:
        raise ValueError(f"{out}: holds a run already (checkpoints/latest); drop --no-resume to continue it")
    info = {
        **info,
        "command": "dynfm " + " ".join(sys.argv[1:]) if sys.argv else "",
        "world_size": world,
        "torch": torch.__version__,
        "threads": torch.get_num_threads(),
    }
    res = train(model, train_set, val_set, cfg, out_dir=out, resume=True, info=info)
    if rank == 0:
        print(
            json.dumps(
                {
                    "steps": res.steps,
                    "tokens": res.tokens,
                    "wall_seconds": round(res.wall_seconds, 1),
                    "cpu_seconds": round(res.cpu_seconds, 1),
                    "train_loss": res.train_loss,
                    "best_val": res.best_val,
                    "out": str(out),
                }
            )
        )
        if args.release:
            rel = Path(args.release)
            meta = model_folder.read_config(out)
            dtype = torch.bfloat16 if args.release_dtype == "bf16" else None
            info = meta.get("info", {})
            model_folder.save_model(rel, model.state_dict(), meta["model_config"], dtype=dtype, info=info)
            for name in ("loss.csv", "loss.png", "train_result.json"):
                if (out / name).is_file():
                    atomic_write_bytes(rel / name, (out / name).read_bytes())
            print(f"released {rel}")
    return 0


def _setup(args: argparse.Namespace) -> None:
    import torch  # heavy: see the note at the imports

    from dynfm.training.trainer import init_distributed_from_env

    if args.threads:
        torch.set_num_threads(args.threads)
    init_distributed_from_env()
    torch.manual_seed(args.seed)


def run_pretrain(args: argparse.Namespace) -> int:
    from dynfm.networks.model_folder import load_pretrained  # heavy: see the note at the imports
    from dynfm.networks.transformer import DynTransformer, preset

    _setup(args)
    t0 = time.time()
    train_set = _load(args, "train")
    val_set = _load(args, "val")
    model = DynTransformer(preset(args.model))
    lineage: dict[str, Any] = {}
    if args.init_from:
        init, meta = load_pretrained(args.init_from)
        if init.cfg.to_dict() == model.cfg.to_dict():
            model.load_state_dict(init.state_dict())
        else:
            try:  # the same network without the later options: grow it (new inputs start at zero)
                model.load_grown(init.state_dict(), init.cfg)
            except ValueError as exc:
                raise ValueError(
                    f"--init-from {args.init_from}: its model config is not the {args.model} preset ({exc}); "
                    f"pass --model to match it"
                ) from exc
        prior = meta.get("info", {})
        lineage = {
            "init_from": str(args.init_from),
            "init_from_info": {
                k: prior.get(k)
                for k in (
                    "dataset",
                    "steps",
                    "tokens",
                    "wall_seconds",
                    "cpu_seconds",
                    "command",
                    "threads",
                    "best_val",
                    "init_from",
                    "init_from_info",
                )
                if k in prior
            },
        }
    info = {
        "mode": "pretrain",
        "preset": args.model,
        "dataset": train_set.dataset or args.dataset,
        "dataset_preset": args.preset,
        "n_train": len(train_set),
        "n_val": len(val_set),
        "n_params": model.n_params,
        "data_seconds": round(time.time() - t0, 1),
        **lineage,
    }
    return _run(args, model, train_set, val_set, DEFAULTS_PRETRAIN, info)


def run_finetune(args: argparse.Namespace) -> int:
    from dynfm.networks.model_folder import load_pretrained  # heavy: see the note at the imports

    _setup(args)
    model, meta = load_pretrained(args.checkpoint)
    kw = {"fraction": args.fraction, "repeat": args.repeat} if args.fraction is not None else {}
    train_set = _load(args, "train", **kw)
    val_set = _load(args, "val")
    info = {
        "mode": "finetune",
        "from": str(args.checkpoint),
        "from_info": meta.get("info", {}),
        "dataset": train_set.dataset or args.dataset,
        "fraction": args.fraction,
        "repeat": args.repeat,
        "n_train": len(train_set),
        "n_val": len(val_set),
        "n_params": model.n_params,
    }
    return _run(args, model, train_set, val_set, DEFAULTS_FINETUNE, info)
