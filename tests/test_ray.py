"""Ray scale-out: ``--ray auto`` gives the in-process results (a small local cluster: 2 CPUs, no dashboard)."""

import csv
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("ray")

ROOT = Path(__file__).resolve().parents[1]
RAY = ["--ray", "auto", "--ray-cpus", "2"]


def nnws(args: list, cwd: Path, timeout: float = 600) -> str:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run([sys.executable, "-m", "nnwarmstart", *args], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=timeout)
    assert proc.returncode == 0, f"{args}: exit {proc.returncode}\n{proc.stdout[-2000:]}\n{proc.stderr[-3000:]}"
    return proc.stdout


def rows(path: Path) -> list:
    with open(path / "per_scenario.csv") as fh:
        return list(csv.DictReader(fh))


def test_eval_quick_on_ray_equals_in_process(tmp_path):
    # the OMPL baselines stop on a wall-clock budget, so their plans differ from run to run on a busy machine
    # whatever runs them; the learned methods and the reference are deterministic
    methods = ["--methods", "network,refined,refined-naive,reference", "--examples", "0", "--quiet"]
    nnws(["eval", "--quick", "--out", "local", *methods], tmp_path)
    nnws(["eval", "--quick", "--out", "ray", *methods, *RAY], tmp_path)
    local, ray = rows(tmp_path / "local"), rows(tmp_path / "ray")
    assert len(local) == len(ray) == 12 * 4
    strict = 0
    for a, b in zip(local, ray):
        a, b = dict(a), dict(b)
        a.pop("time_ms"), b.pop("time_ms")
        assert (a["scenario"], a["method"]) == (b["scenario"], b["method"])
        if "time_limit" in (a["status"], b["status"]):
            continue  # a solve that IPOPT's CPU-time limit (0.1 s) cut or nearly cut is a timing, not a result
        assert a == b
        strict += 1
    assert strict >= 44
    assert any(r["feasible"] == "True" and r["method"] == "refined" for r in local)


def test_generate_and_reachable_on_ray_equal_in_process(tmp_path):
    for name, extra in (("local", ["--workers", "1"]), ("ray", RAY)):
        nnws(["generate", "--out", f"gen_{name}", "--n", "40", "--seed", "5", "--shard-size", "20", "--quiet", *extra],
             tmp_path)
        nnws(["reachable", "--map", str(ROOT / "examples" / "intersection.npy"), "--stride", "16", "--headings", "8",
              "--out", f"reach_{name}", "--quiet", *(["--workers", "1"] if name == "local" else RAY)], tmp_path)
    for shard in sorted((tmp_path / "gen_local").glob("*.npz")):
        a, b = np.load(shard), np.load(tmp_path / "gen_ray" / shard.name)
        assert sorted(a.files) == sorted(b.files)
        for key in a.files:
            assert np.array_equal(a[key], b[key]), (shard.name, key)
    a, b = np.load(tmp_path / "reach_local" / "reachable.npz"), np.load(tmp_path / "reach_ray" / "reachable.npz")
    assert a["valid"].sum() > 0
    for key in a.files:
        assert np.array_equal(a[key], b[key]), key


def test_bad_ray_settings_are_typed_errors():
    from nnwarmstart.distributed import ray_session
    from nnwarmstart.errors import InputError

    with pytest.raises(InputError, match="cannot reach"):
        with ray_session("127.0.0.1:1"):
            pass
    with pytest.raises(InputError, match="positive"):
        with ray_session("auto", num_cpus=0):
            pass
