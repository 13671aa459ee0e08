"""The two recipes under names of their own: fm-pre-r1 / fm-ft-r1 (the first), fm-pre / fm-ft (the second).

The first recipe's models are exactly what ``fm-pre`` / ``fm-ft`` were until 2026-12-15 (the same
weights, the same fine-tuning defaults) and their committed results say so; the second recipe's
load the ``fm-3.4m-r2`` network and fine-tune with ``R2_FINETUNE``.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from dynfm import models
from dynfm.fileio import sha256_file
from dynfm.models import catalog
from dynfm.models.foundation import R2_FINETUNE, FMFinetuned, FMFinetunedR1
from dynfm.networks import model_folder

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "leaderboard" / "results"
R1_FINETUNE = {
    "lr": 1e-4, "epochs": 10.0, "steps": 3000, "batch_size": 64, "warmup_steps": 50, "min_lr_ratio": 0.1,
    "weight_decay": 0.01, "state_noise": 0.05, "val_every": 100, "patience": 5, "ckpt_every": 10**9,
    "precision": "auto",
}


def _records(folder: str) -> list[dict]:
    return [json.loads(x) for x in (RESULTS / folder / "results.jsonl").read_text().splitlines() if x.strip()]


@pytest.fixture(autouse=True)
def _released_weights(monkeypatch: pytest.MonkeyPatch) -> None:
    """The checkout's released folders, whatever the environment points elsewhere."""
    for env in model_folder.RELEASE_ENV.values():
        monkeypatch.delenv(env, raising=False)


def test_fm_ft_r1_loads_the_first_recipes_weights_that_its_records_name() -> None:
    sha = sha256_file(REPO / "baselines" / "fm-pre-r1" / "model.safetensors")
    ft = models.get("fm-ft-r1")
    pre = models.get("fm-pre-r1")
    assert ft.checkpoint_sha256 == pre.checkpoint_sha256 == sha
    assert {r["checkpoint_sha256"] for r in _records("fm-ft-r1")} == {sha}
    assert {r["checkpoint_sha256"] for r in _records("fm-pre-r1")} == {sha}
    assert not ft.model.cfg.residual and not ft.model.cfg.level_scale  # fm-3.4m, the first recipe's network
    assert FMFinetunedR1.train_defaults == R1_FINETUNE and FMFinetunedR1.standardize_default is False
    assert FMFinetunedR1.network_preset == "fm-3.4m"


def test_fm_ft_loads_the_second_recipes_network_and_fine_tunes_with_r2() -> None:
    cfg = model_folder.read_config(REPO / "baselines" / "fm-pre")["model_config"]
    assert cfg["residual"] is True and cfg["level_scale"] is True
    ft = models.get("fm-ft")
    assert ft.model.cfg.residual and ft.model.cfg.level_scale
    assert ft.checkpoint_sha256 == sha256_file(REPO / "baselines" / "fm-pre" / "model.safetensors")
    assert ft.checkpoint_sha256 != models.get("fm-ft-r1").checkpoint_sha256
    assert models.get("fm-pre").checkpoint_sha256 == ft.checkpoint_sha256
    assert FMFinetuned.train_defaults == R2_FINETUNE and FMFinetuned.standardize_default is True
    assert FMFinetuned.network_preset == "fm-3.4m-r2-fit"
    assert ft.standardize is True and ft.train_kwargs["steps"] == 400
    # the in-context fit is grown onto the released weights: at step 0 it changes nothing
    assert ft.model.cfg.context_fit and not models.get("fm-pre").model.cfg.context_fit
    import numpy as np

    rng = np.random.default_rng(0)
    x = rng.standard_normal((3, 32, 4)).astype(np.float32).cumsum(1) * 0.1
    u, uf = rng.standard_normal((3, 32, 1)).astype(np.float32), rng.standard_normal((3, 32, 1)).astype(np.float32)
    np.testing.assert_allclose(ft.predict(x, u, uf), models.get("fm-pre").predict(x, u, uf), rtol=1e-4, atol=1e-4)


def test_the_catalog_says_which_weights_each_recipe_loads() -> None:
    releases = {n: catalog.entry(n).release for n in ("fm-pre", "fm-ft", "fm-pre-r1", "fm-ft-r1")}
    assert releases == {"fm-pre": "fm-pre", "fm-ft": "fm-pre", "fm-pre-r1": "fm-pre-r1", "fm-ft-r1": "fm-pre-r1"}
    assert {"fm-pre", "fm-ft", "fm-pre-r1", "fm-ft-r1"} <= set(catalog.published())
    assert catalog.entry("fm-ft-control").release == "fm-pre-control"
    assert catalog.entry("fm-ft-control").cls.train_defaults == R1_FINETUNE  # a first-recipe experiment
    assert not (REPO / "baselines" / "fm-pre-r2").exists()


@pytest.mark.parametrize("name", ["fm-ft", "fm-ft-r1", "fm-ft-control", "fm-ft-mech"])
def test_a_fine_tuned_cards_config_states_its_classs_defaults(name: str) -> None:
    options = yaml.safe_load((REPO / "baselines" / name / "config.yaml").read_text())["options"]
    defaults = catalog.builtin_class(name).train_defaults
    differ = {k: (v, defaults[k]) for k, v in options.items() if k in defaults and defaults[k] != v}
    assert not differ, f"baselines/{name}/config.yaml states other values than the class: {differ}"
    assert set(options) <= set(defaults)


@pytest.mark.parametrize(("folder", "former"), [("fm-pre-r1", "fm-pre"), ("fm-ft-r1", "fm-ft")])
def test_the_renamed_results_folders_hold_only_the_new_name(folder: str, former: str) -> None:
    recs = _records(folder)
    assert recs and {r["model"] for r in recs} == {folder}
    sub = yaml.safe_load((RESULTS / folder / "submission.yaml").read_text())
    assert sub["name"] == folder and folder in sub["code"]
    assert "first recipe" in sub["notes"] and f"renamed from {former}" in sub["notes"]
    text = (RESULTS / folder / "results.jsonl").read_text()
    assert f'"model":"{former}"' not in text
    # no results of the first recipe's weights under the second recipe's names
    r1 = sha256_file(REPO / "baselines" / "fm-pre-r1" / "model.safetensors")
    for name in ("fm-pre", "fm-ft"):
        if (RESULTS / name).exists():
            assert r1 not in {r.get("checkpoint_sha256") for r in _records(name)}


@pytest.mark.parametrize("name", ["st", "st-r1"])
def test_the_small_transformers_cards_state_their_classs_defaults(name: str) -> None:
    options = yaml.safe_load((REPO / "baselines" / name / "config.yaml").read_text())["options"]
    cls = catalog.builtin_class(name)
    assert options.pop("config") == cls.network_preset
    differ = {k: (v, cls.train_defaults[k]) for k, v in options.items() if cls.train_defaults.get(k, v) != v}
    assert not differ and set(options) <= set(cls.train_defaults), differ


def test_st_is_the_second_recipe_and_st_r1_holds_the_first_recipes_results() -> None:
    st, st_r1 = catalog.builtin_class("st")(), catalog.builtin_class("st-r1")()
    assert st.cfg.residual and st.cfg.level_scale and st.standardize
    assert not (st_r1.cfg.residual or st_r1.cfg.level_scale or st_r1.standardize)
    # the step-budgeted protocols give st the very budget they give fm-ft
    assert st.train_kwargs["steps"] == 400 and st.train_kwargs["epochs"] is None
    recs = _records("st-r1")
    assert recs and {r["model"] for r in recs} == {"st-r1"}
    assert "renamed from st" in yaml.safe_load((RESULTS / "st-r1" / "submission.yaml").read_text())["notes"]
