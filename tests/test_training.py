import csv
from pathlib import Path

import numpy as np
import pytest
import torch
from synthetic_scenarios import make_packed

from nnwarmstart.checkpoint import load_checkpoint, load_model, save_checkpoint
from nnwarmstart.errors import CheckpointError, InputError
from nnwarmstart.losses import LossConfig, planner_loss
from nnwarmstart.network import NetConfig, PlannerNet
from nnwarmstart.training import SDF_STEP, DataConfig, OptimConfig, TrainConfig, train

ROOT = Path(__file__).resolve().parents[1]
TINY_NET = NetConfig(width=8, hidden=32)


@pytest.fixture(autouse=True, scope="module")
def one_thread():
    """One torch thread: on the shared 2-core machine two spinning threads make these steps ~30x slower
    whenever another process runs (3 s against 100 s measured for the 200-step test)."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture(scope="module")
def tiny():
    return make_packed(16, seed=11), make_packed(8, seed=12)


def tiny_config(**training):
    opts = dict(seed=3, epochs=2, batch_size=8, checkpoint_every=1)
    opts.update(training)
    return TrainConfig(DataConfig(val_limit=None), TINY_NET, LossConfig(), OptimConfig(**opts))


def test_a_few_hundred_steps_lower_the_loss(tiny):
    data, _ = tiny
    torch.manual_seed(0)
    net = PlannerNet.from_config(TINY_NET)
    opt = torch.optim.Adam(net.parameters(), lr=1e-3)
    batch = data.batch(torch.arange(len(data)))

    def loss():
        return planner_loss(net.control_points(batch), batch["sdf"], batch["reference"]).total.mean()

    first = loss().item()
    for _ in range(200):
        opt.zero_grad()
        value = loss()
        value.backward()
        torch.nn.utils.clip_grad_norm_(net.parameters(), 10.0)
        opt.step()
    last = loss().item()
    assert first > 0 and last < 0.5 * first


def test_train_writes_logs_and_checkpoints_and_is_repeatable(tiny, tmp_path):
    data, val = tiny
    a = train(tiny_config(), tmp_path / "a", train_data=data, val_data=val, progress=False)
    b = train(tiny_config(), tmp_path / "b", train_data=data, val_data=val, progress=False)
    assert a.finished and len(a.history) == 2
    for name in ("history.csv", "learning_curve.png", "best.pt", "last.pt", "final.pt"):
        assert (tmp_path / "a" / name).is_file()
    final, last = load_checkpoint(tmp_path / "a" / "final.pt"), load_checkpoint(a.last_path)
    assert "optimizer" not in final and "optimizer" in last
    assert all(torch.equal(final["state_dict"][k], v) for k, v in last["state_dict"].items())
    rows = list(csv.DictReader(open(tmp_path / "a" / "history.csv")))
    assert [float(r["epoch"]) for r in rows] == [1.0, 2.0]
    assert all(0.0 <= float(r["val_accuracy"]) <= 1.0 for r in rows)
    assert [r["train_loss"] for r in a.history] == [r["train_loss"] for r in b.history]
    best = load_checkpoint(a.best_path)
    assert best["meta"]["config"]["training"]["lr"] == 5e-4
    assert "torch" in best["meta"]["versions"] and best["meta"]["metrics"]["val_accuracy"] == a.best_accuracy
    wa, wb = load_model(a.last_path).state_dict(), load_model(b.last_path).state_dict()
    assert all(torch.equal(wa[k], wb[k]) for k in wa)


@pytest.mark.parametrize("mirror", [0.0, 0.5])
def test_resume_after_a_stop_mid_epoch_gives_the_same_weights(tiny, tmp_path, mirror):
    data, val = tiny
    whole = train(tiny_config(mirror=mirror), tmp_path / "whole", train_data=data, val_data=val, progress=False)
    part = train(tiny_config(max_minutes=1e-6, mirror=mirror), tmp_path / "part", train_data=data, val_data=val,
                 progress=False)
    assert not part.finished
    stored = load_checkpoint(part.last_path)["meta"]["state"]
    assert stored["epoch"] == 0 and stored["step_in_epoch"] == 1
    done = train(tiny_config(mirror=mirror), tmp_path / "part", resume=True, train_data=data, val_data=val,
                 progress=False)
    assert done.finished
    wa, wb = load_model(whole.last_path).state_dict(), load_model(done.last_path).state_dict()
    for k in wa:
        assert torch.allclose(wa[k], wb[k], atol=1e-6), k
    if mirror:  # the mirrored batches are other batches: other weights than the run without them
        plain = train(tiny_config(), tmp_path / "plain", train_data=data, val_data=val, progress=False)
        wp = load_model(plain.last_path).state_dict()
        assert not all(torch.equal(wa[k], wp[k]) for k in wa)


def test_cosine_schedule_falls_from_lr_to_lr_min_and_resumes_exactly(tiny, tmp_path):
    cfg = OptimConfig(lr=1e-3, lr_min=1e-5, lr_schedule="cosine")
    assert cfg.lr_at(0, 101) == pytest.approx(1e-3) and cfg.lr_at(100, 101) == pytest.approx(1e-5)
    assert cfg.lr_at(50, 101) == pytest.approx(0.5 * (1e-3 + 1e-5))
    assert OptimConfig(lr=1e-3).lr_at(70, 101) == 1e-3
    with pytest.raises(InputError, match="lr_schedule"):
        OptimConfig(lr_schedule="step")
    with pytest.raises(InputError, match="lr_min"):
        OptimConfig(lr=1e-4, lr_min=1e-3)
    data, val = tiny
    opts = dict(lr_schedule="cosine", lr_min=1e-5)
    whole = train(tiny_config(**opts), tmp_path / "whole", train_data=data, val_data=val, progress=False)
    const = train(tiny_config(), tmp_path / "const", train_data=data, val_data=val, progress=False)
    part = train(tiny_config(max_minutes=1e-6, **opts), tmp_path / "part", train_data=data, val_data=val, progress=False)
    done = train(tiny_config(**opts), tmp_path / "part", resume=True, train_data=data, val_data=val, progress=False)
    assert not part.finished and done.finished
    wa, wb = load_model(whole.last_path).state_dict(), load_model(done.last_path).state_dict()
    wc = load_model(const.last_path).state_dict()
    assert all(torch.allclose(wa[k], wb[k], atol=1e-6) for k in wa)
    assert not all(torch.allclose(wa[k], wc[k], atol=1e-6) for k in wa)


def test_anchor_keeps_the_network_near_its_init_network_outside_the_skipped_categories(tiny, tmp_path):
    from nnwarmstart.scenarios.scenario import CATEGORY_NAMES

    data, val = tiny
    torch.manual_seed(4)
    init = PlannerNet.from_config(TINY_NET).eval()
    save_checkpoint(tmp_path / "init.pt", init)
    base = dict(init_from=str(tmp_path / "init.pt"), lr=3e-3, epochs=6, batch_size=4, checkpoint_every=100)
    free = train(tiny_config(**base), tmp_path / "free", train_data=data, val_data=val, progress=False)
    held = train(tiny_config(**base, anchor=1000.0), tmp_path / "held", train_data=data, val_data=val, progress=False)
    everything = [CATEGORY_NAMES[int(c)] for c in set(data.category.tolist())]  # every category skipped: no term
    skipped = train(tiny_config(**base, anchor=1000.0, anchor_skip=everything), tmp_path / "skipped", train_data=data,
                    val_data=val, progress=False)
    batch = val.batch(torch.arange(len(val)))
    with torch.no_grad():
        start = init(batch)

        def drift(path):
            return float(((load_model(path)(batch) - start) ** 2).mean())

        assert 0 < drift(held.last_path) < 0.5 * drift(free.last_path)
    wf, ws = load_model(free.last_path).state_dict(), load_model(skipped.last_path).state_dict()
    assert all(torch.equal(wf[k], ws[k]) for k in wf)
    with pytest.raises(InputError, match="init_from"):
        OptimConfig(anchor=1.0)
    with pytest.raises(InputError, match="unknown categories"):
        OptimConfig(anchor=1.0, init_from="x.pt", anchor_skip=["no_such_category"])
    resumed = train(tiny_config(**{**base, "epochs": 7}, anchor=1000.0), tmp_path / "held", resume=True, train_data=data,
                    val_data=val, progress=False)  # the stored anchor settings match the config's
    assert resumed.finished and len(resumed.history) == 7


def test_resume_with_changed_settings_is_refused(tiny, tmp_path):
    data, val = tiny
    train(tiny_config(epochs=1), tmp_path / "r", train_data=data, val_data=val, progress=False)
    with pytest.raises(CheckpointError, match="lr"):
        train(tiny_config(epochs=2, lr=1e-3), tmp_path / "r", resume=True, train_data=data, val_data=val, progress=False)
    with pytest.raises(CheckpointError, match="no checkpoint"):
        train(tiny_config(), tmp_path / "empty", resume=True, train_data=data, val_data=val, progress=False)


def test_custom_judge_decides_validation_accuracy(tiny, tmp_path):
    data, val = tiny
    res = train(tiny_config(epochs=1), tmp_path / "j", train_data=data, val_data=val, progress=False,
                judge=lambda ctrl, batch: torch.ones(ctrl.shape[0], dtype=torch.bool), judge_name="always")
    assert res.history[0]["val_accuracy"] == 1.0


def test_checkpoint_round_trip_keeps_outputs(tiny, tmp_path):
    data, _ = tiny
    net = PlannerNet.from_config(TINY_NET).eval()
    path = save_checkpoint(tmp_path / "m.pt", net, {"note": "x"})
    again = load_model(path)
    batch = data.batch(torch.arange(4))
    assert torch.equal(net(batch), again(batch))
    assert load_checkpoint(path)["meta"]["note"] == "x"


def test_corrupt_or_foreign_checkpoints_raise_checkpoint_error(tmp_path):
    net = PlannerNet.from_config(TINY_NET)
    good = save_checkpoint(tmp_path / "good.pt", net)
    raw = good.read_bytes()
    (tmp_path / "cut.pt").write_bytes(raw[: len(raw) // 2])
    (tmp_path / "noise.pt").write_bytes(np.random.default_rng(0).bytes(4096))
    torch.save({"weights": torch.zeros(3)}, tmp_path / "foreign.pt")
    torch.save({"format": "nnwarmstart-planner", "obj": Path("x")}, tmp_path / "unsafe.pt")
    for name in ("cut.pt", "noise.pt", "foreign.pt", "unsafe.pt", "missing.pt"):
        with pytest.raises(CheckpointError):
            load_model(tmp_path / name)


def test_mismatched_architecture_raises_checkpoint_error(tmp_path):
    path = save_checkpoint(tmp_path / "m.pt", PlannerNet.from_config(TINY_NET))
    with pytest.raises(CheckpointError, match="width"):
        load_model(path, expect={"width": 16, "hidden": 32})
    data = torch.load(path, weights_only=True)
    data["network"] = '{"depth": 3, "width": 16, "hidden": 32, "use_sdf": true, "patch": 4}'
    torch.save(data, tmp_path / "lie.pt")
    with pytest.raises(CheckpointError, match="do not fit"):
        load_model(tmp_path / "lie.pt")


def test_committed_default_config_loads_and_bad_configs_are_refused(tmp_path):
    cfg = TrainConfig.load(ROOT / "configs" / "default.yaml")
    assert cfg.training.lr == 5e-4 and cfg.training.batch_size == 128 and cfg.loss.gamma == 0.1
    (tmp_path / "bad.yaml").write_text("training:\n  learning_rate: 0.1\n")
    with pytest.raises(InputError, match="learning_rate"):
        TrainConfig.load(tmp_path / "bad.yaml")
    (tmp_path / "worse.yaml").write_text("nets: {}\n")
    with pytest.raises(InputError):
        TrainConfig.load(tmp_path / "worse.yaml")


def test_packed_scenarios_keep_occupancy_exactly_and_sdf_to_half_a_step(tiny):
    from synthetic_scenarios import make_scenarios

    grids, goals, k0s, refs = make_scenarios(3, seed=21)
    from nnwarmstart.training import PackedScenarios

    packed = PackedScenarios(np.stack([g.occupied for g in grids]), np.stack([g.sdf for g in grids]), goals, k0s, refs)
    batch = packed.batch([2, 0])
    assert np.array_equal(batch["occupied"][0].numpy().astype(bool), grids[2].occupied)
    clipped = np.clip(grids[0].sdf, -128 * SDF_STEP, 127 * SDF_STEP)
    assert np.abs(batch["sdf"][1].numpy() - clipped).max() <= SDF_STEP / 2 + 1e-6


def test_two_writers_of_one_cache_file_do_not_collide(tmp_path):
    import threading

    from synthetic_scenarios import make_scenarios

    from nnwarmstart.training import PackedScenarios

    grids, goals, k0s, refs = make_scenarios(2, seed=22)
    packed = PackedScenarios(np.stack([g.occupied for g in grids]), np.stack([g.sdf for g in grids]), goals, k0s, refs)
    target, errors = tmp_path / "cache" / "train.npz", []

    def write():
        try:
            for _ in range(20):
                packed.save(target)
        except Exception as exc:  # noqa: BLE001 - the test reports any failure of a writer
            errors.append(exc)

    threads = [threading.Thread(target=write) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []
    assert np.array_equal(PackedScenarios.load(target).goal.numpy(), packed.goal.numpy())
    assert sorted(p.name for p in target.parent.iterdir()) == ["train.npz"]  # no temporary file left


@pytest.fixture(scope="module")
def shard_dirs(tmp_path_factory):
    from nnwarmstart.scenarios import generate, write_scenarios

    root = tmp_path_factory.mktemp("shards")
    write_scenarios(root / "train", generate(24, seed=901), shard_size=10)
    write_scenarios(root / "val", generate(8, seed=902), shard_size=10)
    return root


def test_load_split_packs_shards_in_parallel_and_caches_them(shard_dirs, tmp_path):
    from nnwarmstart.dataset import ScenarioDataset
    from nnwarmstart.training import load_split

    serial = load_split(shard_dirs / "train", 20, progress=False, workers=1)
    parallel = load_split(shard_dirs / "train", 20, progress=False, workers=2, cache_dir=tmp_path)
    assert len(serial) == len(parallel) == 20
    assert np.array_equal(serial.occupied, parallel.occupied) and torch.equal(serial.sdf, parallel.sdf)
    cached = list(tmp_path.glob("train-20-*.npz"))
    assert len(cached) == 1
    again = load_split(shard_dirs / "train", 20, progress=False, cache_dir=tmp_path)
    assert torch.equal(again.reference, serial.reference) and torch.equal(again.goal, serial.goal)
    item = ScenarioDataset(shard_dirs / "train")[13]
    assert np.abs(serial.batch([13])["sdf"][0].numpy() - np.clip(item["sdf"].numpy(), -3.2, 3.175)).max() <= SDF_STEP / 2 + 1e-6
    cached[0].write_bytes(b"broken")
    assert len(load_split(shard_dirs / "train", 20, progress=False, cache_dir=tmp_path)) == 20


def test_nnws_train_runs_with_the_exact_judge(shard_dirs, tmp_path):
    import yaml

    from nnwarmstart.cli import main

    cfg = {"data": {"train": str(shard_dirs / "train"), "val": str(shard_dirs / "val"), "workers": 1, "cache_dir": None},
           "network": {"width": 8, "hidden": 32}, "training": {"epochs": 1, "batch_size": 8, "seed": 1}}
    (tmp_path / "c.yaml").write_text(yaml.safe_dump(cfg))
    assert main(["train", "--config", str(tmp_path / "c.yaml"), "--out", str(tmp_path / "run"), "--quiet"]) == 0
    rows = list(csv.DictReader(open(tmp_path / "run" / "history.csv")))
    assert len(rows) == 1 and 0.0 <= float(rows[0]["val_accuracy"]) <= 1.0
    assert load_checkpoint(tmp_path / "run" / "best.pt")["meta"]["judge"] == "exact"
    assert main(["train", "--config", str(tmp_path / "c.yaml"), "--out", str(tmp_path / "run"), "--quiet",
                 "--resume", "--epochs", "2"]) == 0
    assert len(list(csv.DictReader(open(tmp_path / "run" / "history.csv")))) == 2
    assert main(["train", "--config", str(tmp_path / "missing.yaml"), "--out", str(tmp_path / "x")]) == 2
