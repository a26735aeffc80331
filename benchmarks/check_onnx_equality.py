"""Equality of the onnxruntime backend with torch on the fixed test scenarios.

For each scenario: the network's control points in the start's local window from the torch network
(``PlannerNet.plan_local``) and from the exported graph under onnxruntime (``OnnxNetwork.plan_local``),
their largest difference [m] (with K > 1 hypotheses: over all K hypotheses of ``plan_hypotheses``, in
score order, and the largest score difference); then ``Planner.plan(..., check=True)`` with each backend, and whether the
exact checker's verdicts (and the statuses) agree. Exits 1 when a control point differs by more than
``--tol`` or a verdict differs.

    python benchmarks/check_onnx_equality.py [--n 1000] [--model model.onnx] [--weights PT] [--json OUT]

Without ``--model`` it exports the network (``--weights`` or the bundled one) to a temporary file first.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # as `nnws` does, before torch loads

import numpy as np  # noqa: E402

from nnwarmstart import Planner  # noqa: E402
from nnwarmstart.onnx_backend import OnnxNetwork, export_onnx  # noqa: E402
from nnwarmstart.scenarios import SPLITS, generate  # noqa: E402
from nnwarmstart.machine import Recorder  # noqa: E402


def compare(n: int, model: Path, weights: str | None = None) -> dict:
    """The figures for the first ``n`` test scenarios (see the module docstring)."""
    torch_planner = Planner(model=weights, backend="torch")
    onnx_planner = Planner(backend="onnxruntime", model=model)
    seed, size = SPLITS["test"]
    diffs, score_diffs, agree, status_agree, feasible = [], [0.0], 0, 0, [0, 0]
    disagreements = []
    t0 = time.perf_counter()
    for k, s in enumerate(generate(n, seed)):
        local = s.grid.local(s.start)
        goal = s.goal.relative_to(s.start)
        a = torch_planner.network.plan_local(local, goal, s.start.kappa).control_points
        b = onnx_planner.network.plan_local(local, goal, s.start.kappa).control_points
        diffs.append(float(np.abs(a - b).max()))
        if torch_planner.network.hypotheses > 1:
            ha = torch_planner.network.plan_hypotheses(local, goal, s.start.kappa)
            hb = onnx_planner.network.plan_hypotheses(local, goal, s.start.kappa)
            diffs.append(max(float(np.abs(pa.control_points - pb.control_points).max()) for (pa, _), (pb, _) in zip(ha, hb)))
            score_diffs.append(max(abs(sa - sb) for (_, sa), (_, sb) in zip(ha, hb)))
        rt = torch_planner.plan(s.grid, s.start, s.goal, check=True)
        ro = onnx_planner.plan(s.grid, s.start, s.goal, check=True)
        agree += rt.feasible == ro.feasible
        status_agree += rt.status == ro.status
        feasible[0] += bool(rt.feasible)
        feasible[1] += bool(ro.feasible)
        if rt.feasible != ro.feasible:
            disagreements.append({"scenario": k, "torch": [rt.status, rt.feasible], "onnxruntime": [ro.status, ro.feasible]})
    d = np.array(diffs)
    return {"n": n, "split_seed": seed, "max_control_point_diff_m": float(d.max()),
            "mean_control_point_diff_m": float(d.mean()), "max_score_diff": float(max(score_diffs)),
            "hypotheses": int(torch_planner.network.hypotheses), "feasibility_agree": int(agree),
            "status_agree": int(status_agree), "feasible_torch": feasible[0], "feasible_onnxruntime": feasible[1],
            "disagreements": disagreements, "model": str(model), "seconds": time.perf_counter() - t0,
            "opset": onnx_planner.network.info.opset, "exporter": onnx_planner.network.info.exporter}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1000, help="test scenarios (default 1000, the whole test split)")
    ap.add_argument("--model", type=Path, default=None, help="exported .onnx (default: export to a temporary file)")
    ap.add_argument("--weights", default=None, help="torch checkpoint to compare with (default: bundled)")
    ap.add_argument("--tol", type=float, default=1e-4, help="largest allowed control point difference [m]")
    ap.add_argument("--json", default=None, help="also write the figures to this JSON file")
    args = ap.parse_args(argv)
    rec = Recorder("check_onnx_equality", args.json)
    with tempfile.TemporaryDirectory() as tmp:
        model = args.model
        if model is None:
            from nnwarmstart.checkpoint import load_model
            from nnwarmstart.network import PlannerNet

            net = load_model(args.weights) if args.weights else PlannerNet.default()
            model = export_onnx(net, Path(tmp) / "model.onnx", weights_source=args.weights or "bundled")
        OnnxNetwork(model)  # fail early on a bad file
        result = compare(args.n, model, args.weights)
    print(f"{result['n']} test scenarios ({result['exporter']}, opset {result['opset']}): max control point "
          f"difference {result['max_control_point_diff_m']:.2e} m (mean {result['mean_control_point_diff_m']:.2e}); "
          f"feasibility agrees on {result['feasibility_agree']}/{result['n']} (feasible: torch "
          f"{result['feasible_torch']}, onnxruntime {result['feasible_onnxruntime']}); status agrees on "
          f"{result['status_agree']}/{result['n']}; {result['seconds']:.0f} s; load {os.getloadavg()[0]:.2f}")
    rec.finish(result)
    if result["hypotheses"] > 1:
        print(f"K = {result['hypotheses']} hypotheses compared; max score difference {result['max_score_diff']:.2e}")
    ok = (result["max_control_point_diff_m"] <= args.tol and result["feasibility_agree"] == result["n"]
          and result["max_score_diff"] <= args.tol)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
