"""Leave-one-family-out (eval.generalization): the held-out family never enters the training mix, its test
problems are that family's only, finished runs are reused, and rows carry the three judged accuracies."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from eval.generalization import (LOFO_FAMILIES, LofoSettings, _group_data, family_model, family_rows, family_seeds,
                                 family_sources, generic_base, group_model, group_name, group_study, held_out,
                                 held_out_group, training_mix)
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


def _labelled_pool(tmp_path: Path, n: int) -> Path:
    """A stand-in city pool: path-first scenarios relabelled city / city_noisy (the merge only reads labels)."""
    import dataclasses

    from nnwarmstart.scenarios.generator import generate
    from nnwarmstart.scenarios.storage import write_scenarios

    scen = [dataclasses.replace(s, category="city" if k % 3 else "city_noisy")
            for k, s in enumerate(generate(n, 99, ("parking",)))]
    return write_scenarios(tmp_path / "pool", scen, shard_size=4)


def test_group_holds_out_every_family_and_rejects_overlaps(tmp_path: Path):
    group = ("u_turn", "parking", "city")
    out = held_out_group(group)
    assert set(out) == {"u_turn", "u_turn_tight", "parking", "parking_tight", "city"}
    mix = training_mix(group)
    assert not set(out) & set(mix) and abs(sum(mix.values()) - 1.0) < 1e-9
    assert group_name(group) == "u_turn+parking+city" and group_name(("u_turn",)) == "u_turn"
    assert training_mix(("u_turn",)) == training_mix("u_turn")
    with pytest.raises(InputError):
        held_out_group(("u_turn", "u_turn"))
    settings = LofoSettings(Path("configs/generalization.yaml"), 1.0, 10, 4, 0, tmp_path, 2, workers=1)
    with pytest.raises(InputError, match="two groups"):
        group_study([("u_turn", "parking"), ("parking",)], settings, progress=False, log=lambda _: None)
    with pytest.raises(InputError, match="not a dataset"):
        LofoSettings(Path("configs/generalization.yaml"), 1.0, 10, 4, 0, tmp_path, 2, city_pool=(tmp_path,))


def test_group_data_takes_city_windows_from_the_pool_without_sharing_them(tmp_path: Path):
    from nnwarmstart.scenarios.storage import load_split, read_manifest

    pool = _labelled_pool(tmp_path, 14)
    group = ("bay_entry", "side_street")
    settings = LofoSettings(Path("configs/generalization.yaml"), 1.0, 12, 6, 0, tmp_path / "runs", 2, workers=1,
                            city_pool=(pool,))
    mix = training_mix(group)
    train_dir, val_dir = _group_data(group, mix, settings, tmp_path / "runs" / "g", progress=False)
    train, val = load_split(train_dir), load_split(val_dir)
    assert len(train) == 12 and len(val) == 6
    cats = {s.category for s in train + val}
    assert not cats & set(held_out_group(group))
    n_city = sum(s.category.startswith("city") for s in train)
    assert n_city == round(12 * (mix["city"]))
    spans = [r["range"] for r in read_manifest(train_dir)["merged_from"]] + \
            [r["range"] for r in read_manifest(val_dir)["merged_from"]]
    (lo_t, hi_t), (lo_v, hi_v) = spans[0], spans[2]
    assert lo_t == 0 and hi_v == 14 and hi_t <= lo_v  # front for training, back for validation
    key = lambda s: s.goal.as_array().tobytes()  # noqa: E731
    assert not {key(s) for s in train if s.category.startswith("city")} & \
        {key(s) for s in val if s.category.startswith("city")}
    small = LofoSettings(Path("configs/generalization.yaml"), 1.0, 40, 6, 0, tmp_path / "runs2", 2, workers=1,
                         city_pool=(pool,))
    with pytest.raises(InputError, match="city pool holds"):
        _group_data(group, mix, small, tmp_path / "runs2" / "g", progress=False)


def test_generic_share_joins_the_mix_and_is_never_held_out():
    from nnwarmstart.scenarios.generic import RANDOM_PATH

    mix = training_mix(("u_turn", "city"), 0.3)
    assert mix[RANDOM_PATH] == pytest.approx(0.3) and abs(sum(mix.values()) - 1.0) < 1e-9
    base = training_mix(("u_turn", "city"))
    assert all(mix[c] == pytest.approx(0.7 * w) for c, w in base.items())
    assert RANDOM_PATH not in LOFO_FAMILIES
    with pytest.raises(InputError):
        held_out(RANDOM_PATH)
    with pytest.raises(InputError, match="generic share"):
        training_mix("u_turn", 1.0)
    with pytest.raises(InputError, match="generic share"):
        LofoSettings(Path("configs/generalization.yaml"), 1.0, 10, 4, 0, Path("."), 2, generic=-0.1)


def test_command_line_groups_reuse_a_finished_group_and_judge_each_family(tmp_path: Path):
    from nnwarmstart.cli import main

    weights = Path(__file__).resolve().parents[1] / "nnwarmstart" / "data" / "planner_default.pt"
    base = tmp_path / "runs" / "without-parking+u_turn"
    base.mkdir(parents=True)
    (base / "done.json").write_text(json.dumps({"weights": str(weights)}))
    out = tmp_path / "out"
    assert main(["ablate", "--studies", "generalization", "--groups", "parking,u_turn", "--n", "1", "--workers", "1",
                 "--lofo-runs", str(tmp_path / "runs"), "--quiet", "--out", str(out)]) == 0
    rows = next(iter(json.loads((out / "ablation.json").read_text())["studies"].values()))
    assert [r["family"] for r in rows] == ["parking", "u_turn"]
    assert all(r["group"] == ["parking", "u_turn"] and r["weights"] == "held out with 2 families" for r in rows)
    assert main(["ablate", "--studies", "generalization", "--groups", "parking;parking", "--n", "1",
                 "--lofo-runs", str(tmp_path / "runs"), "--quiet", "--out", str(out)]) == 2


def test_generic_base_sees_only_the_generic_family_and_starts_every_group(tmp_path: Path):
    import torch

    from nnwarmstart.scenarios.generic import RANDOM_PATH
    from nnwarmstart.scenarios.storage import load_split

    settings = LofoSettings(Path("configs/smoke.yaml"), 0.05, 8, 4, 0, tmp_path, 2, workers=1, generic=0.3,
                            pretrain_min=0.05, pretrain_n=8)
    weights = group_model(("u_turn", "chicane"), settings, progress=False)
    base = tmp_path / "generic-base"
    assert {s.category for s in load_split(base / "data" / "train")} == {RANDOM_PATH}
    done = json.loads((tmp_path / "without-u_turn+chicane" / "done.json").read_text())
    base_weights = json.loads((base / "done.json").read_text())["weights"]
    assert done["init_from"] == base_weights and done["pretrain_min"] == 0.05
    meta = json.loads(torch.load(weights, map_location="cpu", weights_only=True)["meta"])
    assert meta["config"]["training"]["init_from"] == base_weights
    # a finished run is reused only with the settings it was trained with
    assert group_model(("u_turn", "chicane"), settings, progress=False) == weights
    other = LofoSettings(Path("configs/smoke.yaml"), 0.05, 8, 4, 0, tmp_path, 2, workers=1, generic=0.3)
    with pytest.raises(InputError, match="pretrain_min"):
        group_model(("u_turn", "chicane"), other, progress=False)
    reseeded = LofoSettings(Path("configs/smoke.yaml"), 0.05, 8, 4, 1, tmp_path, 2, workers=1, generic=0.3,
                            pretrain_min=0.05, pretrain_n=8)
    with pytest.raises(InputError, match="seed"):
        generic_base(reseeded, progress=False)
    bigger = dataclasses.replace(settings, pretrain_n=16)
    with pytest.raises(InputError, match="pretrain_n"):
        generic_base(bigger, progress=False)
    # the base does not depend on the groups' generic share: one base serves every share
    assert generic_base(dataclasses.replace(settings, generic=0.5), progress=False) == Path(base_weights)
    with pytest.raises(InputError, match="pretrain_min"):
        LofoSettings(Path("configs/smoke.yaml"), 1.0, 8, 4, 0, tmp_path, 2, pretrain_min=-1.0)
