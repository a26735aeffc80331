"""`nnws eval --scenarios` on user files (own frames, invalid files) and `nnws eval --frame world`."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
import torch

from nnwarmstart.cli import main
from nnwarmstart.geometry import Pose
from nnwarmstart.network import PlannerNet
from nnwarmstart.scenarios import Scenario, ScenarioFile, generate, generate_one, load, save


@pytest.fixture(scope="module")
def weights(tmp_path_factory):
    from nnwarmstart.checkpoint import save_checkpoint

    torch.manual_seed(0)
    return save_checkpoint(tmp_path_factory.mktemp("w") / "net.pt", PlannerNet())


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    d = tmp_path_factory.mktemp("user")
    for k, sc in enumerate(generate(2, 5)):
        save(sc, d / f"a{k}.json")
    world = generate_one(5, 2, frame="world", resolution=0.1)
    save(Scenario(world.grid, world.start, world.goal, world.reference, "Loading dock B"), d / "dock.json")
    (d / "broken.json").write_text('{"map": "a0.png", "start": [0, 0, 0], "goal": ')
    blocked = generate(4, 5)[3]
    g = blocked.goal
    save(Scenario(blocked.grid.with_box(g.x - 0.3, g.x + 0.3, g.y - 0.3, g.y + 0.3), blocked.start, g,
                  None, "blocked bay"), d / "blocked.json")
    far = generate(5, 5)[4]
    save(Scenario(far.grid, far.start, far.goal, None, "custom"), d / "far.json")
    spec = json.loads((d / "far.json").read_text())
    spec["goal"] = [30.0, 0.0, 0.0]  # beyond the 25.6 m window (and the map)
    (d / "far.json").write_text(json.dumps(spec))
    return d


@pytest.fixture(scope="module")
def results(tmp_path_factory, folder, weights):
    out = tmp_path_factory.mktemp("out")
    code = main(["eval", "--scenarios", str(folder), "--methods", "network,reference", "--out", str(out),
                 "--weights", str(weights), "--examples", "6", "--quiet"])
    assert code == 0
    return out


def test_invalid_files_are_reported_and_the_rest_evaluated(results) -> None:
    summary = json.loads((results / "summary.json").read_text())
    bad = {b["source"]: b for b in summary["invalid"]}
    assert set(bad) == {"broken.json", "blocked.json", "far.json"}
    assert "not a readable JSON" in bad["broken.json"]["reason"]
    assert "goal footprint is in collision" in bad["blocked.json"]["reason"]
    assert "window" in bad["far.json"]["reason"]
    for name in ("network", "reference"):
        m = summary["methods"][name]
        assert m["n"] == 3 and m["invalid"] == 3
    # the references of the valid files pass the exact checker on their own maps
    assert summary["methods"]["reference"]["accuracy"] == 1.0
    with open(results / "per_scenario.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 6 * 2
    invalid = [r for r in rows if r["status"] == "invalid"]
    assert {r["source"] for r in invalid} == set(bad) and all(r["reason"] for r in invalid)
    assert all(r["feasible"] == "False" for r in invalid)
    assert summary["meta"]["invalid"] == 3
    table = (results / "table.md").read_text()
    assert "3 invalid problem(s)" in table and "blocked.json" in table


def test_user_category_names_appear_in_the_category_table(results) -> None:
    summary = json.loads((results / "summary.json").read_text())
    assert "Loading dock B" in summary["methods"]["network"]["by_category"]
    table = (results / "table.md").read_text()
    assert "| Loading dock B |" in table
    # invalid problems are listed with the category their file named, when it could be read
    assert "blocked bay" in table


def test_files_are_judged_on_their_own_map(folder) -> None:
    # what the evaluation plans: the user's map, frame and resolution, not a resampled window
    s = ScenarioFile(str(folder / "dock.json")).load()
    assert s.grid.resolution == pytest.approx(0.1) and s.grid.shape == (640, 640)
    assert s.start.x != 0.0 and s.category == "Loading dock B"
    w = load(folder / "dock.json")
    assert w.grid.shape == (128, 128) and w.start == Pose(0.0, 0.0, 0.0, s.start.kappa)


def test_eval_world_frame(tmp_path, weights) -> None:
    code = main(["eval", "--frame", "world", "--resolution", "0.2", "--n", "3", "--methods", "network,reference",
                 "--out", str(tmp_path), "--weights", str(weights), "--examples", "1", "--quiet"])
    assert code == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["meta"]["frame"] == "world" and summary["meta"]["resolution"] == 0.2
    assert summary["methods"]["reference"]["n"] == 3 and summary["methods"]["reference"]["accuracy"] == 1.0
    assert summary["invalid"] == []


@pytest.mark.parametrize("argv", [
    ["--resolution", "0.05"],                       # a resolution needs --frame world
    ["--frame", "world", "--resolution", "-1"],
    ["--frame", "world", "--scenarios", "x.json"],  # files keep their own frame
])
def test_eval_frame_options_are_checked(tmp_path, argv) -> None:
    assert main(["eval", "--n", "1", "--methods", "reference", "--out", str(tmp_path), "--quiet", *argv]) == 2


def test_evaluate_streams_sources() -> None:
    from eval.run import evaluate
    from nnwarmstart.scenarios import GeneratedScenario

    def sources():
        for k in range(2):
            yield GeneratedScenario(5, k, "world", 0.2)

    rows = evaluate(sources(), ["reference"], progress=False)
    assert [r["source"] for r in rows] == ["5:0", "5:1"] and all(r["feasible"] for r in rows)
    assert np.isfinite([r["time_ms"] for r in rows]).all()


def test_a_method_refusing_a_valid_problem_counts_as_a_failure(monkeypatch) -> None:
    from eval import run
    from nnwarmstart.errors import GoalError

    def refuse(scenario, index):
        raise GoalError("too close for this method")

    monkeypatch.setitem(run._WORKER, "methods", {"picky": refuse})
    monkeypatch.setitem(run._WORKER, "vehicle", __import__("nnwarmstart").Vehicle())
    rows = run._run_one((0, generate(1, 5)[0]))
    assert rows[0]["status"] == "refused" and rows[0]["feasible"] is False and "too close" in rows[0]["reason"]
    summary = run.summarize_rows(rows, ["picky"])
    assert summary["methods"]["picky"]["n"] == 1 and summary["methods"]["picky"]["accuracy"] == 0.0
    assert summary["invalid"] == []
