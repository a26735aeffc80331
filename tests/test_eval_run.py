"""`nnws eval`, `nnws ablate`, `nnws reachable` and the analysis notebook on tiny inputs."""

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from nnwarmstart.cli import main
from nnwarmstart.network import PlannerNet


@pytest.fixture(scope="module")
def weights(tmp_path_factory):
    from nnwarmstart.checkpoint import save_checkpoint

    torch.manual_seed(0)
    return save_checkpoint(tmp_path_factory.mktemp("w") / "net.pt", PlannerNet())


@pytest.fixture(scope="module")
def results(tmp_path_factory, weights):
    out = tmp_path_factory.mktemp("eval")
    code = main(["eval", "--n", "4", "--methods", "network,refined,planner,refined-naive,reference,bitstar-dubins",
                 "--out", str(out), "--weights", str(weights), "--examples", "2", "--quiet"])
    assert code == 0
    return out


def test_eval_writes_summary_csv_table_and_plots(results):
    summary = json.loads((results / "summary.json").read_text())
    methods = summary["methods"]
    assert list(methods) == ["network", "refined", "planner", "refined-naive", "reference", "bitstar-dubins"]
    for name, m in methods.items():
        assert m["n"] == 4 and 0.0 <= m["accuracy"] <= 1.0
        assert set(m["time_ms"]) == {"mean", "std", "median", "p95"}
        assert "by_category" in m and sum(b["n"] for b in m["by_category"].values()) == 4
    assert methods["reference"]["accuracy"] == 1.0  # the generator's paths are feasible by construction
    assert methods["network"]["time_ms"]["median"] > 0
    # the pipeline falls back on the search where the (untrained) network's seed does not refine
    assert methods["planner"]["accuracy"] >= methods["refined"]["accuracy"]
    rows = (results / "per_scenario.csv").read_text().splitlines()
    assert len(rows) == 1 + 4 * 6 and rows[0].startswith("scenario,category,method")
    planner_rows = [r.split(",") for r in rows[1:] if r.split(",")[2] == "planner"]
    assert {r[3] for r in planner_rows} <= {"refined", "search_only", "failed"}
    for name in ("accuracy_vs_time.png", "time_histograms.png", "examples.png"):
        assert (results / name).stat().st_size > 5_000
    assert "| refined |" in (results / "table.md").read_text()


def test_eval_user_scenario_files(tmp_path, weights):
    from nnwarmstart.scenarios import generate, save

    for k, sc in enumerate(generate(2, 5)):
        save(sc, tmp_path / "in" / f"s{k}.json")
    code = main(["eval", "--scenarios", str(tmp_path / "in"), "--methods", "network,reference", "--out",
                 str(tmp_path / "out"), "--weights", str(weights), "--examples", "0", "--quiet"])
    assert code == 0
    assert json.loads((tmp_path / "out" / "summary.json").read_text())["methods"]["network"]["n"] == 2


def test_eval_rejects_unknown_method(tmp_path):
    assert main(["eval", "--n", "2", "--methods", "network,magic", "--out", str(tmp_path)]) == 2


def test_ablate_small(tmp_path, weights):
    code = main(["ablate", "--out", str(tmp_path), "--n", "3", "--weights", str(weights), "--studies", "warm,knots",
                 "--knots-values", "0,2", "--quiet"])
    assert code == 0
    doc = json.loads((tmp_path / "ablation.json").read_text())
    warm = doc["studies"]["(1) warm start vs naive start"]
    assert [r["setting"] for r in warm] == ["network seed", "naive seed (phi = 0)"]
    assert all(r["n"] == 3 and r["iterations_median"] >= 0 for r in warm)
    assert len(doc["studies"]["(4) knot insertion"]) == 2
    md = (tmp_path / "ablation.md").read_text().splitlines()
    assert sum(line.startswith("|---") for line in md) == 2


def test_ablate_pipeline_stages_add_up(tmp_path):
    code = main(["ablate", "--out", str(tmp_path), "--n", "6", "--studies", "pipeline", "--quiet"])
    assert code == 0
    rows = json.loads((tmp_path / "ablation.json").read_text())["studies"]["(6) pipeline stages"]
    assert [r["setting"] for r in rows] == ["solved by hypothesis 1", "solved by a later hypothesis",
                                            "solved from the search seed", "search path only (search_only)",
                                            "failed", "all"]
    *stages, everything = rows
    assert everything["n"] == 6 and sum(r["n"] for r in stages) == 6
    assert sum(r["share"] for r in stages) == pytest.approx(1.0)
    assert rows[0]["n"] >= 4 and rows[0]["accuracy"] == 1.0  # the bundled network solves most test problems
    assert rows[0]["search_ms"] == 0.0 and rows[0]["refine_network_ms"] > 0
    assert (tmp_path / "6.png").stat().st_size > 5_000
    assert "| failed |" in (tmp_path / "ablation.md").read_text()


def test_reachable_small(tmp_path, weights):
    from nnwarmstart.scenarios import generate

    generate(1, 3003)[0].grid.to_npy(tmp_path / "map.npy")
    code = main(["reachable", "--map", str(tmp_path / "map.npy"), "--stride", "32", "--headings", "4",
                 "--weights", str(weights), "--out", str(tmp_path / "r"), "--workers", "1", "--quiet"])
    assert code == 0
    data = np.load(tmp_path / "r" / "reachable.npz")
    assert data["valid"].shape == (4, 4, 4) and data["valid"].any()
    assert data["feasible_network"].shape == data["valid"].shape
    assert not (data["feasible_refined"] & ~data["valid"]).any()
    assert (tmp_path / "r" / "reachable.png").stat().st_size > 5_000


def test_analysis_notebook_runs(results, monkeypatch):
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    nb = nbformat.read(Path(__file__).parents[1] / "notebooks" / "analysis.ipynb", as_version=4)
    monkeypatch.setenv("NNWS_RESULTS", str(results))
    nbclient.NotebookClient(nb, timeout=300, kernel_name="python3").execute()
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    assert not any(o.get("output_type") == "error" for o in outputs)
    assert any("refined" in str(o.get("data", {}).get("text/markdown", "")) for o in outputs)


def test_naive_seeds_reach_every_planner_method():
    from eval.methods import build_methods
    from nnwarmstart.planning.seeds import NaiveSeeds

    from nnwarmstart.planner import Planner

    methods = build_methods(("planner", "planner-forward", "hypotheses"), planner={"options": {}, "seeds": "naive"})
    assert len(methods) == 3
    for name, method in methods.items():  # each method's planner plans from the naive seed alone
        planners = [c.cell_contents for c in method.__closure__ if isinstance(c.cell_contents, Planner)]
        assert len(planners) == 1 and isinstance(planners[0].network, NaiveSeeds), name
    reverse = {name: [c.cell_contents for c in m.__closure__][0].options.reverse for name, m in methods.items()}
    assert reverse == {"planner": "auto", "planner-forward": "never", "hypotheses": "auto"}


def test_a_worker_that_cannot_start_fails_the_run_instead_of_hanging(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).parents[1]
    code = ("from eval.run import evaluate\n"
            "from nnwarmstart.scenarios import generate\n"
            f"evaluate(generate(4, seed=3), ['network'], weights={str(tmp_path / 'missing.pt')!r}, workers=2, progress=False)\n")
    run = subprocess.run([sys.executable, "-c", code], cwd=root, capture_output=True, text=True, timeout=240)
    assert run.returncode != 0 and "missing.pt" in run.stderr
