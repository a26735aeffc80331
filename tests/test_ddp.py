"""Data-parallel training: ``torchrun -m nnwarmstart train`` on 2 CPU processes (gloo) with configs/smoke.yaml."""

import csv
import os
import subprocess
import sys
from pathlib import Path

import pytest

from nnwarmstart.checkpoint import load_checkpoint

ROOT = Path(__file__).resolve().parents[1]


def _env() -> dict:
    return {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1"}


def _run(args: list, cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    proc = subprocess.run([sys.executable, *args], cwd=cwd, env=_env(), capture_output=True, text=True, timeout=timeout)
    assert proc.returncode == 0, f"{args}: exit {proc.returncode}\n{proc.stdout[-2000:]}\n{proc.stderr[-3000:]}"
    return proc


def test_python_m_nnwarmstart_is_the_cli(tmp_path):
    out = _run(["-m", "nnwarmstart", "--help"], tmp_path).stdout
    for command in ("plan", "eval", "reachable", "generate", "train"):
        assert command in out


@pytest.fixture(scope="module")
def smoke_data(tmp_path_factory):
    work = tmp_path_factory.mktemp("smoke")
    _run(["-m", "nnwarmstart", "generate", "--out", "data/smoke/train", "--n", "300", "--seed", "901", "--workers", "1",
          "--quiet"], work)
    _run(["-m", "nnwarmstart", "generate", "--out", "data/smoke/val", "--n", "100", "--seed", "902", "--workers", "1",
          "--quiet"], work)
    return work


def _torchrun(work: Path, out: str, *extra: str) -> subprocess.CompletedProcess:
    return _run(["-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2", "-m", "nnwarmstart",
                 "train", "--config", str(ROOT / "configs" / "smoke.yaml"), "--out", out, "--quiet", *extra], work)


def _history(path: Path) -> list:
    with open(path) as fh:
        return list(csv.DictReader(fh))


def test_torchrun_two_processes_one_checkpoint_one_log_and_resume(smoke_data):
    proc = _torchrun(smoke_data, "runs/ddp")
    out = smoke_data / "runs" / "ddp"
    # one log and one set of checkpoints (rank 0 writes), not one per process
    assert sorted(p.name for p in out.iterdir()) == ["best.pt", "final.pt", "history.csv", "last.pt", "learning_curve.png"]
    assert proc.stdout.count("best validation accuracy") == 1  # rank 0 reports
    rows = _history(out / "history.csv")
    assert [r["epoch"] for r in rows] == ["1"]
    # 300 scenarios, global batch 32 (16 per process): 10 steps, as one process would take
    assert rows[0]["step"] == "10"
    meta = load_checkpoint(out / "last.pt")["meta"]
    assert meta["world_size"] == 2 and meta["state"]["epoch"] == 1 and meta["train_size"] == 300
    _torchrun(smoke_data, "runs/ddp", "--resume", "--epochs", "2")
    rows = _history(out / "history.csv")
    assert [r["epoch"] for r in rows] == ["1", "2"] and rows[1]["step"] == "20"
    assert load_checkpoint(out / "last.pt")["meta"]["state"]["epoch"] == 2
