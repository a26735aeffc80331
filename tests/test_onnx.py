"""ONNX export and the onnxruntime backend: graph contents, metadata, equality with torch,
planning without importing torch, and the error paths."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import onnx
import pytest
import torch

from nnwarmstart import CheckpointError, InputError, OccupancyGrid, Planner, Pose, ShapeError, Vehicle
from nnwarmstart.cli import main
from nnwarmstart.network import PlannerNet
from nnwarmstart.onnx_backend import OnnxNetwork, export_onnx

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def model(tmp_path_factory):
    """The bundled network exported by `nnws export` (which also checks it against torch)."""
    path = tmp_path_factory.mktemp("onnx") / "sub" / "model.onnx"
    assert main(["export", "--onnx", str(path), "--verify", "4"]) == 0
    return path


def _inputs(b, seed, sdf=False):
    rng = np.random.default_rng(seed)
    occ = (rng.random((b, 128, 128)) < 0.05).astype(np.float32)
    goal = rng.uniform([5, -6, -1.5], [22, 6, 1.5], (b, 3)).astype(np.float32)
    kappa0 = rng.uniform(-0.2, 0.2, b).astype(np.float32)
    batch = {"occupied": occ, "goal": goal, "kappa0": kappa0}
    if sdf:
        batch["sdf"] = rng.normal(0, 3, (b, 128, 128)).astype(np.float32)
    return batch


def _torch_points(net, batch):
    with torch.inference_mode():
        return net.control_points({k: torch.from_numpy(v) for k, v in batch.items()}).double().numpy()


def test_metadata_records_opset_and_dynamic_batch(model):
    m = onnx.load(str(model))
    meta = {p.key: json.loads(p.value) for p in m.metadata_props}
    opset = next(o.version for o in m.opset_import if o.domain in ("", "ai.onnx"))
    assert meta["nnwarmstart.opset"] == opset == 17
    assert meta["nnwarmstart.depth"] == 3 and meta["nnwarmstart.use_sdf"] is False
    assert [i.name for i in m.graph.input] == ["occupied", "goal", "kappa0"]
    assert [o.name for o in m.graph.output] == ["control_points", "phi", "hypotheses", "scores"]
    assert meta["nnwarmstart.hypotheses"] == PlannerNet.default().hypotheses  # the exported (bundled) network's K
    assert meta["nnwarmstart.vehicle"]["width"] == Vehicle().width
    for value in [*m.graph.input, *m.graph.output]:
        assert value.type.tensor_type.shape.dim[0].dim_param  # symbolic, not a fixed batch size
    net = OnnxNetwork(model)
    assert net.info.opset == 17 and net.info.kappa_max == Vehicle().kappa_max and net.vehicle == Vehicle()


@pytest.mark.parametrize("b", [1, 5, 64])
def test_control_points_match_torch_for_any_batch(model, b):
    net = PlannerNet.default()
    batch = _inputs(b, b)
    got = OnnxNetwork(model).control_points(batch["occupied"], batch["goal"], batch["kappa0"])
    assert got.shape == (b, 12, 2)
    assert np.abs(got - _torch_points(net, batch)).max() < 1e-4
    # the tree construction is in the graph: the end points are the goals, P0 the origin
    assert np.allclose(got[:, -1], batch["goal"][:, :2], atol=1e-5) and np.allclose(got[:, 0], 0, atol=1e-6)


@pytest.mark.parametrize("dynamo", [False, True])
def test_sdf_network_exports_with_either_exporter(tmp_path, dynamo):
    torch.manual_seed(3)
    net = PlannerNet(width=8, hidden=32, use_sdf=True).eval()
    with torch.no_grad():  # larger outputs than at initialisation, so the tree is exercised
        net.head[-1].weight.mul_(20.0)
    path = export_onnx(net, tmp_path / "sdf.onnx", dynamo=dynamo)
    onnx_net = OnnxNetwork(path)
    assert onnx_net.config.use_sdf and onnx_net.input_names == ("occupied", "sdf", "goal", "kappa0")
    assert onnx_net.info.exporter.endswith("dynamo" if dynamo else "torchscript")
    batch = _inputs(3, 0, sdf=True)
    got = onnx_net.control_points(batch["occupied"], batch["goal"], batch["kappa0"], sdf=batch["sdf"])
    assert np.abs(got - _torch_points(net, batch)).max() < 1e-4
    with pytest.raises(InputError):
        onnx_net.control_points(batch["occupied"], batch["goal"], batch["kappa0"])


def test_plan_local_and_batch_match_torch(model):
    from nnwarmstart.scenarios import SPLITS, generate

    torch_net, onnx_net = PlannerNet.default(), OnnxNetwork(model)
    scenarios = generate(6, SPLITS["test"][0])
    for s in scenarios:
        local, goal = s.grid.local(s.start), s.goal.relative_to(s.start)
        a = torch_net.plan_local(local, goal, s.start.kappa).control_points
        b = onnx_net.plan_local(local, goal, s.start.kappa).control_points
        assert np.abs(a - b).max() < 1e-4
    problems = [(s.grid, s.start, s.goal) for s in scenarios]
    planner = Planner(backend="onnxruntime", model=model)
    batch = planner.plan_batch(problems, refine=False)
    single = [planner.plan(*p, refine=False) for p in problems]
    for r1, r2 in zip(batch, single):
        assert np.abs(r1.path.control_points - r2.path.control_points).max() < 1e-4


_NO_TORCH = """
import json, sys
from nnwarmstart import Planner
from nnwarmstart.scenarios import SPLITS, generate
planner = Planner(backend="onnxruntime", model=sys.argv[1])
out = []
for s in generate(3, SPLITS["test"][0]):
    r = planner.plan(s.grid, s.start, s.goal, check=True)
    out.append([r.status, r.feasible, len(r.to_ros_path("map", 1.0).poses)])
print(json.dumps({"results": out, "torch": "torch" in sys.modules}))
"""


def test_onnxruntime_planning_imports_no_torch(model):
    run = subprocess.run([sys.executable, "-c", _NO_TORCH, str(model)], capture_output=True, text=True,
                         cwd=ROOT, timeout=300)
    assert run.returncode == 0, run.stderr
    got = json.loads(run.stdout.strip().splitlines()[-1])
    assert got["torch"] is False
    assert [r[0] for r in got["results"]] == ["refined"] * 3 and all(r[1] is True for r in got["results"])
    assert all(r[2] == 256 for r in got["results"])


def test_equality_script_on_50_test_scenarios(model, tmp_path):
    out = tmp_path / "eq.json"
    run = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "check_onnx_equality.py"), "--n", "50",
                          "--model", str(model), "--json", str(out)], capture_output=True, text=True, cwd=ROOT,
                         timeout=600)
    assert run.returncode == 0, run.stdout + run.stderr
    res = json.loads(out.read_text())
    assert res["n"] == 50 and res["max_control_point_diff_m"] < 1e-4
    assert res["feasibility_agree"] == 50 and res["disagreements"] == []


def test_bad_models_and_backends_raise_typed_errors(model, tmp_path):
    with pytest.raises(CheckpointError):
        OnnxNetwork(tmp_path / "missing.onnx")
    (tmp_path / "junk.onnx").write_bytes(b"not a model")
    with pytest.raises(CheckpointError):
        OnnxNetwork(tmp_path / "junk.onnx")
    x = onnx.helper.make_tensor_value_info("x", onnx.TensorProto.FLOAT, [1])
    y = onnx.helper.make_tensor_value_info("y", onnx.TensorProto.FLOAT, [1])
    # a valid model that any onnxruntime loads (an opset and IR version it supports), but not one of ours
    foreign = onnx.helper.make_model(onnx.helper.make_graph([onnx.helper.make_node("Identity", ["x"], ["y"])], "g", [x], [y]),
                                     opset_imports=[onnx.helper.make_opsetid("", 17)], ir_version=9)
    onnx.save(foreign, str(tmp_path / "foreign.onnx"))
    with pytest.raises(CheckpointError, match="nnws export"):
        OnnxNetwork(tmp_path / "foreign.onnx")
    with pytest.raises(InputError):
        Planner(backend="onnxruntime")
    with pytest.raises(InputError):
        Planner(backend="tensorflow")
    with pytest.raises(InputError, match="kappa_max"):
        Planner(Vehicle(kappa_max=0.3), backend="onnxruntime", model=model)
    with pytest.raises(InputError):
        Planner(backend="onnxruntime", network=PlannerNet())
    from nnwarmstart.network import DEFAULT_WEIGHTS

    assert isinstance(Planner(model=DEFAULT_WEIGHTS, backend="torch").network, PlannerNet)  # torch backend, a checkpoint file
    with pytest.raises(InputError):
        Planner(network=PlannerNet(), model=DEFAULT_WEIGHTS)
    with pytest.raises(InputError):
        export_onnx(object(), tmp_path / "x.onnx")
    with pytest.raises(InputError):
        export_onnx(PlannerNet(), tmp_path / "x.onnx", opset=7)
    net = OnnxNetwork(model)
    with pytest.raises(ShapeError):
        net.plan_local(OccupancyGrid.empty((64, 64)), Pose(10, 0, 0))
    with pytest.raises(ShapeError):
        net.control_points(np.zeros((2, 128, 128)), np.zeros((3, 3)), np.zeros(2))
    with pytest.raises(InputError):
        net.control_points(np.zeros((1, 128, 128)), np.full((1, 3), np.nan), np.zeros(1))


def test_deployment_doc_example_runs(capsys):
    import re

    text = (ROOT / "docs" / "deployment.md").read_text()
    block = re.findall(r"```python\n(.*?)```", text, flags=re.S)[0]
    exec(compile(block, "docs/deployment.md", "exec"), {"__name__": "__docs__"})
    out = capsys.readouterr().out
    assert "refined True 256" in out
