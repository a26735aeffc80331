"""The research notebooks run from top to bottom on small inputs (nbclient, in a fresh kernel at the
repository root) and show what they promise."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
import torch

from nnwarmstart.cli import main
from nnwarmstart.network import PlannerNet

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

ROOT = Path(__file__).parents[1]


def run_notebook(name: str, monkeypatch, **env: str) -> list[dict]:
    """Execute ``notebooks/NAME.ipynb`` with ``env`` set; its outputs (fails on any error cell)."""
    for key, value in env.items():
        monkeypatch.setenv(key, value)
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    nb = nbformat.read(ROOT / "notebooks" / f"{name}.ipynb", as_version=4)
    nbclient.NotebookClient(nb, timeout=300, kernel_name="python3", resources={"metadata": {"path": str(ROOT)}}).execute()
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    errors = [o for o in outputs if o.get("output_type") == "error"]
    assert not errors, errors[0].get("evalue") if errors else ""
    return outputs


def text(outputs: list[dict]) -> str:
    return "\n".join(str(o.get("text", "")) + str(o.get("data", {}).get("text/markdown", "")) for o in outputs)


def images(outputs: list[dict]) -> int:
    return sum("image/png" in o.get("data", {}) for o in outputs)


@pytest.fixture(scope="module")
def random_weights(tmp_path_factory):
    from nnwarmstart.checkpoint import save_checkpoint

    torch.manual_seed(0)
    return save_checkpoint(tmp_path_factory.mktemp("w") / "net.pt", PlannerNet())


def test_plan_dissected(monkeypatch):
    out = run_notebook("plan_dissected", monkeypatch, NNWS_SPLIT="hard", NNWS_INDEX="5")
    shown = text(out)
    assert "hard[5]" in shown and "status" in shown
    assert "| network[0] |" in shown and "| network[3] |" in shown  # the bundled network's 4 hypotheses
    assert "| seed | status | verified |" in shown and "min clearance" in shown
    assert "| refine_network |" in shown or "| network |" in shown
    assert images(out) >= 3


def test_failures(tmp_path, monkeypatch, random_weights):
    results = tmp_path / "eval"
    assert main(["eval", "--split", "hard", "--n", "4", "--methods", "network,planner", "--weights",
                 str(random_weights), "--examples", "0", "--quiet", "--out", str(results)]) == 0
    out = run_notebook("failures", monkeypatch, NNWS_RESULTS=str(results), NNWS_WORST="2")
    shown = text(out)
    assert "judged plans" in shown and "| category | network | planner |" in shown
    assert "| method | reason | plans |" in shown and "| method | status | plans | of which rejected |" in shown
    assert images(out) >= 1


def test_ablations(tmp_path, monkeypatch):
    from nnwarmstart.checkpoint import save_checkpoint

    for depth in (2, 3):
        torch.manual_seed(depth)
        save_checkpoint(tmp_path / "runs" / f"depth{depth}" / "best.pt", PlannerNet(depth=depth))
    assert main(["ablate", "--n", "3", "--studies", "warm,depth,hypotheses", "--depths", "2,3", "--depth-runs",
                 str(tmp_path / "runs"), "--k-values", "1,2,4", "--quiet", "--out", str(tmp_path / "a")]) == 0
    out = run_notebook("ablations", monkeypatch, NNWS_ABLATION=str(tmp_path / "a"))
    shown = text(out)
    assert "3 studies" in shown and "naive seed (phi = 0)" in shown and "D = 3" in shown and "K = 4" in shown
    assert images(out) >= 3


def test_reachable(monkeypatch):
    out = run_notebook("reachable", monkeypatch, NNWS_STRIDE="32", NNWS_HEADINGS="4")
    shown = text(out)
    assert "admissible goals (4 x 4 positions x 4 headings)" in shown
    assert "network:" in shown and "refined:" in shown
    assert images(out) >= 3
