"""Kind ``training-free``: no fit, no pretraining, ranked (unlike ``reference``); messages say which kind fits."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from dynfm.harness.model_spec import ModelSpecError, resolve_model
from dynfm.harness.runner import run_benchmark
from dynfm.harness.submission import SubmissionError, kind_hint, parse_submission
from test_harness_toys import make_results, toy_loader, toy_sha

GOOD = {"name": "extrapolator", "kind": "training-free", "trained_on_eval_data": False}

MODEL = '''
import numpy as np


class LinearExtrapolator:
    """Continues the last context step: no fit, no pretraining (written from docs/submitting.md)."""
    name = "extrapolator"
    kind = "training-free"

    def fit(self, train, val, *, seed):
        pass

    def predict(self, x_ctx, u_ctx, u_future):
        step = x_ctx[:, -1:, :] - x_ctx[:, -2:-1, :]
        return x_ctx[:, -1:, :] + np.arange(1, u_future.shape[1] + 1)[None, :, None] * step


class Bogus(LinearExtrapolator):
    kind = "analytical"
'''


def test_the_kind_that_fits_two_facts() -> None:
    assert kind_hint(pretrained=False, trains=False) == "training-free"
    assert kind_hint(pretrained=True, trains=False) == "zero-shot"
    assert kind_hint(pretrained=False, trains=True) == "from-scratch"
    assert kind_hint(pretrained=True, trains=True) == "fine-tuned"


def test_submission_messages_say_which_kind_fits() -> None:
    assert parse_submission(GOOD, "s.yaml").kind == "training-free"
    with pytest.raises(SubmissionError, match="field 'pretraining_data'.*not pretrained is kind training-free"):
        parse_submission({**GOOD, "kind": "zero-shot"}, "s.yaml")
    with pytest.raises(SubmissionError, match="field 'pretraining_data'.*not pretrained is kind from-scratch"):
        parse_submission({**GOOD, "kind": "fine-tuned"}, "s.yaml")
    with pytest.raises(SubmissionError, match="training-free means no pretraining.*is kind zero-shot"):
        parse_submission({**GOOD, "pretraining_data": ["rkhs-pretrain"]}, "s.yaml")
    with pytest.raises(SubmissionError, match=r"field 'kind': must be one of .*training-free: neither pretrained"):
        parse_submission({**GOOD, "kind": "analytic"}, "s.yaml")


def test_a_bad_kind_attribute_is_refused_before_any_run(tmp_path: Path) -> None:
    (tmp_path / "m.py").write_text(MODEL)
    with pytest.raises(ModelSpecError, match="attribute 'kind' is 'analytical'.*training-free"):
        resolve_model(f"{tmp_path / 'm.py'}:Bogus")


def test_a_training_free_model_runs_at_zero_validates_and_is_ranked(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from dynfm.harness.protocol_files import load_protocol
    from dynfm.leaderboard.cli import build_leaderboard
    from dynfm.leaderboard.validate import validate_folder

    bench, results = make_results(tmp_path)
    monkeypatch.setenv("DYNFM_BENCHMARK", str(bench))
    (tmp_path / "m.py").write_text(MODEL)
    spec = resolve_model(f"{tmp_path / 'm.py'}:LinearExtrapolator")
    assert spec.kind == "training-free" and spec.zero_shot("training-free")
    run_benchmark(spec.spec, load_protocol("toy"), results_dir=results, progress=False, loader=toy_loader)
    sub = (results / "extrapolator" / "submission.yaml").read_text()
    assert "kind: training-free" in sub and "pretraining_data: null" in sub
    rep = validate_folder(results / "extrapolator", current_sha=toy_sha)
    assert rep.ok, rep
    assert {r["fraction"] for r in rep.records} == {0.0}
    res = build_leaderboard(results, tmp_path / "board", current_sha=toy_sha, make_plots=False)
    mine = [e for e in res.entries if e.model == "extrapolator"]
    assert mine and all(e.ranked and e.rank is not None for e in mine)
    oracle = [e for e in res.entries if e.model == "oracle"]
    assert oracle and not any(e.ranked for e in oracle)  # a reference is shown, never ranked
    assert np.isfinite([e.median for e in mine]).all()


def test_a_from_scratch_folder_that_never_trained_is_told_its_kind(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from dynfm.harness.protocol_files import load_protocol
    from dynfm.leaderboard.validate import validate_folder

    bench, results = make_results(tmp_path)
    monkeypatch.setenv("DYNFM_BENCHMARK", str(bench))
    (tmp_path / "m.py").write_text(MODEL)
    run_benchmark(f"{tmp_path / 'm.py'}:LinearExtrapolator", load_protocol("toy"), results_dir=results,
                  progress=False, loader=toy_loader)
    path = results / "extrapolator" / "submission.yaml"
    path.write_text(path.read_text().replace("kind: training-free", "kind: from-scratch"))
    rep = validate_folder(results / "extrapolator", current_sha=toy_sha)
    assert not rep.ok
    assert any("must train, but every record" in e and "is kind training-free" in e for e in rep.errors), rep
