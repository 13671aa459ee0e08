"""``dynfm bench plan``: the protocol's matrix counted per model, steps from the manifests."""

from __future__ import annotations

import math
from pathlib import Path

from dynfm.cli import main
from dynfm.harness.plan import fit_steps, plan, pool_size, seconds_per_step
from dynfm.harness.protocol_files import load_protocol

REPO = Path(__file__).resolve().parents[1]


def test_quick_protocol_counts_and_steps() -> None:
    proto = load_protocol(REPO / "benchmark" / "quick.yaml")
    models = ["lr", "fm-ft-r1", "fm-ft", "fm-pre-r1", "persistence"]
    plans = {p.model: p for p in plan(proto, models, time_steps=False)}
    trained = sum(len(d.fractions) for d in proto.datasets) * proto.repeats
    assert plans["lr"].fits == plans["fm-ft-r1"].fits == plans["fm-ft"].fits == trained == 4 * 3 * 5
    assert plans["fm-pre-r1"].runs == plans["persistence"].runs == len(proto.datasets) and plans["fm-pre-r1"].fits == 0
    fixed = proto.dataset("cartpole-fixed-zero@v1")
    n = pool_size(fixed, 0.02, 0)
    assert n == 400  # 2 % of the 20,000-trajectory pool
    # the trainer's rule: min(steps, ceil(epochs * N / batch)) with fm-ft-r1's defaults (10 epochs, batch 64, <= 3000)
    assert fit_steps("fm-ft-r1", n, {}) == math.ceil(10 * 400 / 64)
    assert fit_steps("fm-ft-r1", 20000, {}) == 3000
    # the second recipe's fm-ft: a step budget that does not shrink with the pool
    assert fit_steps("fm-ft", n, {}) == fit_steps("fm-ft", 20000, {}) == 400
    assert plans["lr"].steps == 0 and plans["fm-ft-r1"].steps > 0


def test_a_renamed_builtin_reads_its_former_names_budget() -> None:
    from dynfm.harness.model_spec import resolve_model
    from dynfm.models import catalog

    proto = load_protocol(REPO / "benchmark" / "quick.yaml")
    assert "fm-ft-r1" not in proto.budgets and catalog.budget_keys("fm-ft-r1") == ("fm-ft-r1", "fm-ft")
    # quick was published before the rename: it caps fm-ft-r1 under its former name, as it capped fm-ft
    assert resolve_model("fm-ft-r1").budget(proto, "fm-ft-r1") == {"max_seconds": 40}
    assert proto.budget("fm-ft-r1") == proto.budget("no-such-model") == {}  # by its own name alone: "*"
    assert catalog.budget_keys("st") == ("st",)


def test_timing_a_training_step_and_the_command(capsys) -> None:
    assert 0 < seconds_per_step("st", "cpu", steps=1) < 30
    assert main(["bench", "plan", "--protocol", "ip02-fewshot", "--model", "lr", "fnn", "--no-timing"]) == 0
    out = capsys.readouterr().out
    assert "protocol ip02-fewshot" in out and "fnn" in out
    assert main(["bench", "plan", "--model", "gpt"]) == 2
    assert "not built-in models" in capsys.readouterr().err


def test_an_untimed_plan_prints_no_hours_and_a_control_protocol_names_its_command(capsys) -> None:
    assert main(["bench", "plan", "--protocol", "ip02-fewshot", "--model", "lr", "fnn", "--no-timing"]) == 0
    out = capsys.readouterr().out
    assert "≈ 0.0 h" not in out and "training total: not timed (" in out and "optimizer steps in all" in out
    assert main(["bench", "plan", "--protocol", "control-steps"]) == 2
    err = capsys.readouterr().err
    assert "is a closed-loop protocol" in err and "dynfm control run --model MODEL --protocol control-steps" in err
