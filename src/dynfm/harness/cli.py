"""``dynfm bench run``: run a protocol on one model and write its results folder.

``dynfm bench run --model SPEC --protocol smoke`` writes
``leaderboard/results/<name>/{submission.yaml,results.jsonl}``; a rerun resumes. ``SPEC`` is a
built-in name, ``path/to/model.py:ClassName``, ``package.module:ClassName`` or an entry point of
group ``dynfm.models``; ``--protocol`` is a profile name of ``benchmark/`` or the path of a
protocol file (docs/protocols.md). The help lists the built-in models and protocols from the one
list of each (`dynfm.models.catalog`, the ``benchmark/`` folder), so it cannot drift.
"""

from __future__ import annotations

import argparse
import sys
import textwrap

from dynfm.harness import plan as plan_doc
from dynfm.harness.model_spec import unavailable_builtins
from dynfm.harness.plan import plan, render
from dynfm.harness.protocol_datasets import check_datasets
from dynfm.harness.protocol_files import builtin_protocols, load_protocol
from dynfm.harness.runner import run_benchmark
from dynfm.harness.submission import KINDS
from dynfm.models import catalog
from dynfm.models.catalog import BUILTINS

CATALOG = "{catalog of built-in models and protocols}"


def _catalog() -> str:
    """The built-in models (with their kinds) and protocols, for ``--help``: from the one list of each."""
    models = ", ".join(f"{e.name} ({e.kind})" for e in catalog.entries())
    protos = ", ".join(builtin_protocols()) or "none found (no checkout)"
    return "\n\n".join(
        textwrap.fill(t, 96, break_on_hyphens=False)  # a name such as fm-pre-mech stays on one line
        for t in (
            f"built-in models: {models}; 'all' runs every one whose optional library and weights are here "
            "(a line for each other one says why and how to enable it).",
            f"protocols (benchmark/): {protos}; or the path of a protocol file of your own (docs/protocols.md).",
        )
    )


class _CatalogHelp(argparse.RawDescriptionHelpFormatter):
    """Fills in `_catalog` when help is printed: the kinds come from the model classes, whose
    modules import torch, which ``dynfm`` must not pay for each time it builds its parser."""

    def add_text(self, text: str | None) -> None:
        if text and CATALOG in text:
            text = text.replace(CATALOG, _catalog())
        super().add_text(text)


class _Items(argparse.Action):
    """A list option that takes ``a b`` and ``a,b`` alike (a comma list is what people type), each
    item converted by ``convert`` with the item named in the error."""

    def __init__(self, *args, convert=str, **kwargs) -> None:
        self.convert = convert
        super().__init__(*args, nargs="+", **kwargs)

    def __call__(self, parser, namespace, values, option_string=None) -> None:
        items = []
        for item in (i.strip() for v in values for i in v.split(",")):
            if not item:
                continue
            try:
                items.append(self.convert(item))
            except ValueError:
                parser.error(f"{option_string}: {item!r} is not a {self.convert.__name__}")
        setattr(namespace, self.dest, items)


def _parse_bool(v: str) -> bool:
    low = v.strip().lower()
    if low in ("true", "yes", "1"):
        return True
    if low in ("false", "no", "0"):
        return False
    raise argparse.ArgumentTypeError(f"expected true or false, got {v!r}")


def cmd_run(args: argparse.Namespace) -> int:
    protocol = load_protocol(args.protocol)
    overrides = {}
    if args.pretraining_data:
        overrides["pretraining_data"] = args.pretraining_data
    if args.trained_on_eval_data is not None:
        overrides["trained_on_eval_data"] = args.trained_on_eval_data
    if args.notes:
        overrides["notes"] = args.notes
    if args.code:
        overrides["code"] = args.code
    specs = list(BUILTINS) if args.model == "all" else [args.model]
    if args.name and len(specs) > 1:
        raise ValueError("--name applies to one model; not with --model all")
    if args.model == "all":  # every built-in this machine can run; each other one is a line saying why
        skipped = unavailable_builtins(protocol)
        for name, why in skipped.items():
            print(f"--model all: skipping {name}: {why}", file=sys.stderr)
        specs = [s for s in specs if s not in skipped]
    worst = 0
    for spec in specs:
        summary = run_benchmark(
            spec,
            protocol,
            results_dir=args.results_dir,
            name=args.name,
            kind=args.kind,
            datasets=args.datasets,
            fractions=args.fractions,
            threads=args.threads,
            engine=args.engine,
            workers=args.workers,
            address=args.address,
            progress=not args.no_progress,
            device=args.device,
            ray_num_cpus=args.workers if args.engine == "ray" and args.workers > 1 else None,
            retry_failed=args.retry_failed,
            submission_overrides=overrides,
            done_in=args.done_in,
        )
        print(summary)
        if summary.failed:  # new failures or old ones a rerun skipped: never "nothing new" with exit 0
            worst = max(worst, 1)
    if worst:
        print(
            "some runs failed: their records say why (status failed, field error); "
            "fix the model and rerun with --retry-failed (the commands above)",
            file=sys.stderr,
        )
    return worst


def cmd_plan(args: argparse.Namespace) -> int:
    protocol = load_protocol(args.protocol)
    check_datasets(protocol)  # an unknown dataset or a mismatched transfer pair names the file and field
    models = list(BUILTINS) if args.model == ["all"] else args.model
    unknown = sorted(set(models) - set(BUILTINS))  # the plan times the built-ins' own networks
    if unknown:
        raise ValueError(f"dynfm bench plan: {unknown} are not built-in models ({', '.join(BUILTINS)})")
    print(render(protocol, plan(protocol, models, device=args.device, time_steps=not args.no_timing), args.device))
    return 0


def cmd_simulation(args: argparse.Namespace) -> int:
    """Print the simulation-RMSE table of a protocol's records (with the multi-step prediction RMSE of
    its test windows beside it); ``--cards`` writes each dataset's rows into its card's generated block,
    and the card's published figures (``published.yaml``) with our linear model's ratio to them into a
    second one (so the card's figures are copied by code, never by hand)."""
    from dynfm.data.registry import resolve
    from dynfm.harness import simulation
    from dynfm.harness.results_file import load_results
    from dynfm.markdown_block import replace_block

    protocol = load_protocol(args.protocol)
    df = load_results(args.results_dir)
    print(simulation.simulation_table(df, protocol))
    if args.cards:
        for d in protocol.datasets:
            if d.simulation is None:
                continue
            folder = resolve(d.id).folder
            card = folder / "README.md"
            changed = replace_block(
                card, simulation.CARD_BEGIN, simulation.CARD_END, simulation.simulation_table(df, protocol, d.id)
            )
            published = folder / simulation.PUBLISHED_FILE
            if published.exists():  # the field's published figures beside ours, with their sources
                block = simulation.published_table(simulation.load_published(published), df, protocol, d.id)
                changed |= replace_block(card, simulation.PUBLISHED_BEGIN, simulation.PUBLISHED_END, block)
            print(f"{card}: {'updated' if changed else 'unchanged'}", file=sys.stderr)
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``run``, ``plan`` and ``simulation`` to ``dynfm bench``."""

    protos = " | ".join(builtin_protocols())
    pl = subparsers.add_parser(
        "plan",
        help="count a protocol's runs and training steps per model and time them on a device",
        description=(plan_doc.__doc__ or "") + "\n" + CATALOG,
        formatter_class=_CatalogHelp,
    )
    pl.add_argument("--protocol", default="paper", help=f"{protos} | path/to/protocol.yaml (default paper)")
    pl.add_argument(
        "--model", action=_Items, default=["all"], help=f"built-in models: {', '.join(BUILTINS)} (default: all)"
    )
    pl.add_argument("--device", default="cpu", help="where to time the training steps, e.g. cuda")
    pl.add_argument("--no-timing", action="store_true", help="count only; do not time training steps")
    pl.set_defaults(func=cmd_plan)

    p = subparsers.add_parser(
        "run",
        help="run a benchmark protocol on a model (resumes an interrupted run)",
        description=(__doc__ or "") + "\n" + CATALOG,
        formatter_class=_CatalogHelp,
    )
    p.add_argument(
        "--model",
        required=True,
        help=f"built-in name ({', '.join(BUILTINS)}), path/to/model.py:Class, package.module:Class, entry point, "
        "or 'all' built-ins (those whose optional library and weights are here)",
    )
    p.add_argument("--protocol", default="smoke", help=f"{protos} | path/to/protocol.yaml (default smoke)")
    p.add_argument(
        "--datasets", action=_Items, metavar="ID", help="only these datasets of the protocol (spaces or commas)"
    )
    p.add_argument(
        "--fractions",
        action=_Items,
        convert=float,
        metavar="F",
        help="only these training fractions (e.g. 0.02; 0 = the zero-shot cells); a later run fills in the rest",
    )
    p.add_argument(
        "--threads",
        type=int,
        default=None,
        help="local engine: torch threads per worker (default: the CPU count / --workers); "
        "1 when other jobs share the CPU",
    )
    p.add_argument("--engine", choices=("local", "ray"), default="local")
    p.add_argument(
        "--workers",
        type=int,
        default=1,
        help="runs in parallel: processes (local), CPUs of the local Ray instance (ray)",
    )
    p.add_argument("--address", default=None, help="ray engine: cluster address (default: a local Ray instance)")
    p.add_argument("--results-dir", default="leaderboard/results", help="where <name>/results.jsonl goes")
    p.add_argument("--name", help="submission name (default: the model's name)")
    p.add_argument("--kind", choices=KINDS, help="submission kind when submission.yaml is written the first time")
    p.add_argument("--pretraining-data", nargs="+", metavar="ID", help="submission.yaml pretraining_data")
    p.add_argument(
        "--trained-on-eval-data",
        type=_parse_bool,
        default=None,
        metavar="true|false",
        help="submission.yaml leakage flag (default false)",
    )
    p.add_argument("--code", help="submission.yaml code (URL or path of the model's code)")
    p.add_argument("--notes", help="submission.yaml notes")
    p.add_argument("--device", help="e.g. cuda: given to models whose constructor takes `device` (not hashed)")
    p.add_argument("--retry-failed", action="store_true", help="drop failed records and run them again")
    p.add_argument(
        "--done-in",
        nargs="+",
        metavar="DIR",
        help="results folders whose ok records of this protocol count as done (a ladder rung run into "
        "leaderboard/pending skips the datasets already in leaderboard/results)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_run)

    ps = subparsers.add_parser(
        "simulation",
        help="the field's free-run simulation RMSE of a protocol's records, as a table",
        description=cmd_simulation.__doc__,
    )
    ps.add_argument("--protocol", default="sysid-steps", help=f"{protos} | path/to/protocol.yaml (default sysid-steps)")
    ps.add_argument("--results-dir", default="leaderboard/results", help="the results folders to read")
    ps.add_argument("--cards", action="store_true", help="write each dataset's rows into its card's generated block")
    ps.set_defaults(func=cmd_simulation)
