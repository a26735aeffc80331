"""Leave-one-family-out (eval.generalization): the held-out family never enters the training mix, its test
problems are that family's only, finished runs are reused, and rows carry the three judged accuracies."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from eval.generalization import (LOFO_FAMILIES, LofoSettings, family_model, family_rows, family_seeds,
                                 family_sources, held_out, training_mix)
from nnwarmstart.errors import InputError
from nnwarmstart.scenarios import CATEGORIES, FAMILIES, MIXES, mix_cycle


def test_families_cover_every_generator():
    assert set(CATEGORIES) <= set(LOFO_FAMILIES) and set(FAMILIES) <= set(LOFO_FAMILIES) and "city" in LOFO_FAMILIES
    with pytest.raises(InputError):
        held_out("u_turn_tight")


@pytest.mark.parametrize("family", LOFO_FAMILIES)
def test_held_out_family_is_absent_from_training_and_alone_in_test(family):
    out = held_out(family)
    mix = training_mix(family)
    assert not set(out) & set(mix)
    assert abs(sum(mix.values()) - 1.0) < 1e-9
    assert not set(out) & set(mix_cycle(mix))
    # everything else of the base mix stays
    assert set(mix) == set(MIXES["train-city-hard"]) - set(out)
    sources = family_sources(family, 4)
    assert {s.category_hint() for s in sources} <= set(out)
    assert family_seeds(family, 0) != family_seeds(family, 1)


def test_family_model_reuses_a_finished_run_and_rows_judge_it(tmp_path: Path):
    settings = LofoSettings(Path("configs/generalization.yaml"), 1.0, 10, 4, 0, tmp_path, n_eval=2, workers=1)
    weights = Path(__file__).resolve().parents[1] / "nnwarmstart" / "data" / "planner_default.pt"
    base = tmp_path / "without-parking"
    base.mkdir()
    (base / "done.json").write_text(json.dumps({"weights": str(weights)}))
    assert family_model("parking", settings, progress=False) == weights  # reused: nothing trained
    row = family_rows("parking", str(weights), settings, "held out", progress=False)
    assert row["n"] == 2 and row["family"] == "parking"
    for key in ("network_accuracy", "any_accuracy", "planner_accuracy"):
        assert 0.0 <= row[key] <= 1.0
    assert row["any_accuracy"] >= row["network_accuracy"]


def test_settings_are_checked(tmp_path: Path):
    with pytest.raises(InputError):
        LofoSettings(Path("configs/generalization.yaml"), 0.0, 10, 4, 0, tmp_path, 2)
    with pytest.raises(InputError):
        LofoSettings(Path("configs/generalization.yaml"), 1.0, 0, 4, 0, tmp_path, 2)
