"""The `dynfm` command line: one subcommand group per layer, each registered by its own module.

Every module below exposes ``register(subparsers)``, which adds its commands and sets
``func(args) -> int`` on each. A group's help names its subcommands from what was registered,
so ``dynfm --help`` and ``dynfm datasets --help`` never list a subcommand that does not exist.
Errors of the library (`DataError`, `ValueError`, `KeyError`, `FileNotFoundError`) are printed as
one line naming the file and field, with exit code 2.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from dynfm.version import __version__

# (group, help, modules that register commands into the group); the subcommands are appended
GROUPS: list[tuple[str, str, list[str]]] = [
    ("datasets", "the dataset registry, the cache and your own recordings", ["dynfm.data.cli"]),
    ("train", "pretrain and fine-tune the foundation transformer", ["dynfm.training.cli"]),
    ("bench", "benchmark protocols on a model", ["dynfm.harness.cli"]),
    ("control", "the closed-loop track: MPC and LQR on the cart-pole", ["dynfm.control.cli"]),
    (
        "leaderboard",
        "validate submissions and build the leaderboard",
        ["dynfm.leaderboard.cli", "dynfm.leaderboard.prose"],
    ),
    (
        "plot",
        "MSE-range, trajectory and vector-field plots",
        ["dynfm.leaderboard.plot_cli", "dynfm.plots.trajectory", "dynfm.plots.vector_field"],
    ),
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="dynfm",
        description="Datasets and benchmark suite for foundation models of dynamical systems.",
    )
    parser.add_argument("--version", action="version", version=f"dynfm {__version__}")
    groups = parser.add_subparsers(dest="group", metavar="COMMAND")
    for name, help_text, modules in GROUPS:
        gp = groups.add_parser(name, help=help_text, description=help_text)
        sub = gp.add_subparsers(dest="command", metavar="SUBCOMMAND")
        for mod in modules:
            importlib.import_module(mod).register(sub)
        text = f"{help_text} ({', '.join(sub.choices)})"
        gp.description = text
        groups._choices_actions[-1].help = text  # the line of this group in `dynfm --help`
        gp.set_defaults(func=lambda args, gp=gp: (gp.print_help(), 1)[1])
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 1
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("interrupted; finished work is kept and a rerun resumes", file=sys.stderr)
        return 130
    except (ValueError, KeyError, FileNotFoundError, RuntimeError, OSError) as exc:
        msg = exc.args[0] if isinstance(exc, KeyError) and exc.args else exc
        print(f"dynfm: error: {msg}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
