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
    plans = {p.model: p for p in plan(proto, ["lr", "fm-ft", "fm-pre", "persistence"], time_steps=False)}
    trained = sum(len(d.fractions) for d in proto.datasets) * proto.repeats
    assert plans["lr"].fits == plans["fm-ft"].fits == trained == 4 * 3 * 5
    assert plans["fm-pre"].runs == plans["persistence"].runs == len(proto.datasets) and plans["fm-pre"].fits == 0
    fixed = proto.dataset("cartpole-fixed-zero@v1")
    n = pool_size(fixed, 0.02, 0)
    assert n == 400  # 2 % of the 20,000-trajectory pool
    # the trainer's rule: min(steps, ceil(epochs * N / batch)) with fm-ft's defaults (10 epochs, batch 64, <= 3000)
    assert fit_steps("fm-ft", n, {}) == math.ceil(10 * 400 / 64)
    assert fit_steps("fm-ft", 20000, {}) == 3000
    assert plans["lr"].steps == 0 and plans["fm-ft"].steps > 0


def test_timing_a_training_step_and_the_command(capsys) -> None:
    assert 0 < seconds_per_step("st", "cpu", steps=1) < 30
    assert main(["bench", "plan", "--protocol", "ip02-fewshot", "--model", "lr", "fnn", "--no-timing"]) == 0
    out = capsys.readouterr().out
    assert "protocol ip02-fewshot" in out and "fnn" in out
    assert main(["bench", "plan", "--model", "gpt"]) == 2
    assert "not built-in models" in capsys.readouterr().err
