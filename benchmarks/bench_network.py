"""Inference time of the planner network: torch and onnxruntime, one scenario end to end
and a batch of 256.

Single scenario = ``plan_local`` (input arrays, network, tree control points, the ``BSplinePath``) plus
sampling the spline at 1024 parameters: median and p95 over many calls, on 1 and 2 threads (torch
threads; onnxruntime intra-op threads). Batch = network + control points for 256 scenarios: scenarios
per second. The onnxruntime model is the same network exported by :func:`export_onnx` (tree included).

Hypotheses: for each K of ``--hypotheses`` (default 1,2,4,8), a network of the timed
architecture with K hypotheses (the timed weights where their K matches, else a seeded initialisation:
the time does not depend on the weights) runs ``plan_hypotheses`` (all K paths and scores, best first)
plus sampling the best path at 1024 parameters, one thread, torch and onnxruntime; the K values are
timed in interleaved rounds so machine load hits them alike. The ratio is to the K = 1 ``plan_local``
time of the same rounds (target: <= 1.3).

    .venv/bin/python benchmarks/bench_network.py [--weights FILE] [--onnx FILE] [--repeats 500]
                     [--hypotheses 1,2,4,8] [--baseline FILE] [--json OUT]

``--baseline FILE``: another checkpoint (an earlier bundled network) whose ``plan_hypotheses`` runs in the
same interleaved rounds as the timed weights' own, for the ratio of the two (another architecture or K).

Without ``--weights`` it uses the bundled network if present, else a randomly initialised one of the
default architecture (the time does not depend on the weights). Scenarios come from ``data/test`` when
it exists, else empty local windows with random goals. The machine load (``os.getloadavg``) is printed
beside the figures because the 2-core machine is shared.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

# Passive OpenMP waiting (set before torch loads): on this shared 2-core machine spinning threads make
# 2-thread timings 5-70x worse whenever another process runs (measured: 8.9 ms vs 1.4 ms median).
# Run with OMP_WAIT_POLICY=ACTIVE to see the spinning behaviour.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import numpy as np  # noqa: E402
import torch  # noqa: E402

from nnwarmstart.errors import CheckpointError  # noqa: E402
from nnwarmstart.geometry import Pose  # noqa: E402
from nnwarmstart.grid import OccupancyGrid  # noqa: E402
from nnwarmstart.losses import LOCAL_ORIGIN  # noqa: E402
from nnwarmstart.network import PlannerNet  # noqa: E402
from nnwarmstart.onnx_backend import OnnxNetwork, export_onnx  # noqa: E402
from nnwarmstart.machine import Recorder  # noqa: E402


def _model(weights: str | None) -> tuple[PlannerNet, str]:
    from nnwarmstart.checkpoint import load_model

    if weights:
        return load_model(weights), weights
    try:
        return PlannerNet.default(), "bundled"
    except CheckpointError:
        return PlannerNet().eval(), "random init (default architecture)"


def _scenarios(n: int, seed: int) -> list[tuple[OccupancyGrid, Pose, float]]:
    test = Path("data/test")
    out = []
    if (test / "manifest.json").is_file():
        from nnwarmstart.dataset import ScenarioDataset

        ds = ScenarioDataset(test)
        for i in range(min(n, len(ds))):
            item = ds[i]
            out.append((OccupancyGrid(item["occupied"].numpy().astype(bool), 0.2, LOCAL_ORIGIN),
                        Pose(*item["goal"].double().tolist()), float(item["kappa0"])))
        return out
    rng = np.random.default_rng(seed)
    for _ in range(n):
        out.append((OccupancyGrid.empty(), Pose(rng.uniform(5, 20), rng.uniform(-5, 5), rng.uniform(-0.5, 0.5)),
                    float(rng.uniform(-0.1, 0.1))))
    return out


def single(model: PlannerNet | OnnxNetwork, scenarios: list, repeats: int) -> dict[str, float]:
    """Median and p95 [ms] of plan_local + sample(1024) over ``repeats`` calls cycling through scenarios."""
    for grid, _, _ in scenarios:
        if model.config.use_sdf:
            _ = grid.sdf  # the SDF is cached on the grid (the refiner needs it too); time the network alone
    for k in range(20):
        g, goal, k0 = scenarios[k % len(scenarios)]
        model.plan_local(g, goal, k0).sample(1024)
    times = []
    for k in range(repeats):
        g, goal, k0 = scenarios[k % len(scenarios)]
        t0 = time.perf_counter()
        model.plan_local(g, goal, k0).sample(1024)
        times.append(time.perf_counter() - t0)
    t = np.array(times) * 1e3
    return {"median_ms": float(np.median(t)), "p95_ms": float(np.percentile(t, 95)), "mean_ms": float(t.mean())}


def batched(model: PlannerNet, scenarios: list, size: int = 256, repeats: int = 5) -> dict[str, float]:
    """Scenarios per second for ``forward`` + control points on batches of ``size`` (median of repeats)."""
    pick = [scenarios[k % len(scenarios)] for k in range(size)]
    batch = {
        "occupied": torch.from_numpy(np.stack([g.occupied for g, _, _ in pick]).astype(np.uint8)),
        "goal": torch.tensor([[p.x, p.y, p.theta] for _, p, _ in pick], dtype=torch.float32),
        "kappa0": torch.tensor([k for _, _, k in pick], dtype=torch.float32),
    }
    if model.config.use_sdf:
        batch["sdf"] = torch.from_numpy(np.stack([np.asarray(g.sdf, np.float32) for g, _, _ in pick]))
    with torch.inference_mode():
        model.control_points(batch)
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            model.control_points(batch)
            times.append(time.perf_counter() - t0)
    sec = float(np.median(times))
    return {"batch": size, "seconds": sec, "scenarios_per_s": size / sec}


def batched_onnx(model: OnnxNetwork, scenarios: list, size: int = 256, repeats: int = 5) -> dict[str, float]:
    """As :func:`batched`, for the onnxruntime model (control points come out of the graph)."""
    pick = [scenarios[k % len(scenarios)] for k in range(size)]
    occ = np.stack([g.occupied for g, _, _ in pick]).astype(np.float32)
    goal = np.array([[p.x, p.y, p.theta] for _, p, _ in pick], dtype=np.float32)
    kappa0 = np.array([k for _, _, k in pick], dtype=np.float32)
    sdf = np.stack([np.asarray(g.sdf, np.float32) for g, _, _ in pick]) if model.config.use_sdf else None
    model.control_points(occ, goal, kappa0, sdf)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        model.control_points(occ, goal, kappa0, sdf)
        times.append(time.perf_counter() - t0)
    sec = float(np.median(times))
    return {"batch": size, "seconds": sec, "scenarios_per_s": size / sec}


def hypothesis_rows(model: PlannerNet, scenarios: list, ks: list[int], repeats: int, rounds: int = 5,
                    baseline: PlannerNet | None = None) -> dict:
    """Median [ms] of ``plan_hypotheses`` + sampling the best path, per K and backend, against the K = 1
    ``plan_local`` baseline of the same interleaved rounds (one thread); with ``baseline``, also that
    network's ``plan_hypotheses`` and the timed weights' ratio to it."""
    from dataclasses import replace

    torch.set_num_threads(1)
    tmp = tempfile.TemporaryDirectory()
    torch_nets: dict[int, PlannerNet] = {}
    for k in ks:
        torch.manual_seed(k)
        net = model if model.hypotheses == k else PlannerNet.from_config(replace(model.config, hypotheses=k), model.vehicle)
        torch_nets[k] = net.eval()
    onnx_nets = {k: OnnxNetwork(export_onnx(net, Path(tmp.name) / f"k{k}.onnx"), threads=1) for k, net in torch_nets.items()}
    base_torch = torch_nets.get(1) or PlannerNet.from_config(replace(model.config, hypotheses=1), model.vehicle).eval()
    base_onnx = onnx_nets.get(1) or OnnxNetwork(export_onnx(base_torch, Path(tmp.name) / "k1.onnx"), threads=1)
    calls = {("torch", "plan_local"): lambda g, p, k0: base_torch.plan_local(g, p, k0),
             ("onnxruntime", "plan_local"): lambda g, p, k0: base_onnx.plan_local(g, p, k0)}
    for k in ks:
        calls[("torch", k)] = lambda g, p, k0, n=torch_nets[k]: n.plan_hypotheses(g, p, k0)[0][0]
        calls[("onnxruntime", k)] = lambda g, p, k0, n=onnx_nets[k]: n.plan_hypotheses(g, p, k0)[0][0]
    if baseline is not None:
        nets: dict[tuple[str, str], Any] = {("torch", "weights"): model.eval(), ("torch", "baseline"): baseline.eval()}
        nets[("onnxruntime", "weights")] = OnnxNetwork(export_onnx(model, Path(tmp.name) / "w.onnx"), threads=1)
        nets[("onnxruntime", "baseline")] = OnnxNetwork(export_onnx(baseline, Path(tmp.name) / "b.onnx"), threads=1)
        for key, net in nets.items():
            calls[key] = lambda g, p, k0, n=net: n.plan_hypotheses(g, p, k0)[0][0]
    times: dict[Any, list[float]] = {key: [] for key in calls}
    for key, fn in calls.items():  # warm up
        for j in range(20):
            fn(*scenarios[j % len(scenarios)]).sample(1024)
    per_round = max(1, repeats // rounds)
    for _ in range(rounds):
        for key, fn in calls.items():
            for j in range(per_round):
                g, goal, k0 = scenarios[j % len(scenarios)]
                t0 = time.perf_counter()
                fn(g, goal, k0).sample(1024)
                times[key].append(time.perf_counter() - t0)
    tmp.cleanup()
    out: dict[str, Any] = {}
    for backend in ("torch", "onnxruntime"):
        base = float(np.median(times[(backend, "plan_local")])) * 1e3
        out[f"{backend}_k1_plan_local_ms"] = base
        for k in ks:
            med = float(np.median(times[(backend, k)])) * 1e3
            out[f"{backend}_k{k}_plan_hypotheses_ms"] = med
            out[f"{backend}_k{k}_ratio"] = med / base
        if baseline is not None:
            mine = float(np.median(times[(backend, "weights")])) * 1e3
            theirs = float(np.median(times[(backend, "baseline")])) * 1e3
            out[f"{backend}_weights_ms"], out[f"{backend}_baseline_ms"] = mine, theirs
            out[f"{backend}_ratio_to_baseline"] = mine / theirs
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--weights", default=None, help="checkpoint to time (default: bundled or random)")
    ap.add_argument("--repeats", type=int, default=500, help="single-scenario calls per thread setting")
    ap.add_argument("--onnx", default=None, help="exported model to time (default: export --weights to a temporary file)")
    ap.add_argument("--json", default=None, help="also write the figures to this JSON file")
    ap.add_argument("--hypotheses", default="1,2,4,8", help="K values of the hypotheses rows (empty: none)")
    ap.add_argument("--baseline", default=None, help="checkpoint timed against --weights in the same rounds")
    args = ap.parse_args(argv)
    rec = Recorder("bench_network", args.json)
    ks = [int(v) for v in args.hypotheses.split(",") if v.strip()]
    model, source = _model(args.weights)
    model.eval()
    scenarios = _scenarios(64, 0)
    tmp = tempfile.TemporaryDirectory()
    onnx_path = args.onnx or export_onnx(model, Path(tmp.name) / "model.onnx")
    result = {"omp_wait_policy": os.environ.get("OMP_WAIT_POLICY"), "weights": source, "parameters": model.n_parameters, "network": model.config.__dict__,
              "load_before": os.getloadavg()}
    for threads in (1, 2):
        torch.set_num_threads(threads)
        result[f"single_{threads}_thread"] = single(model, scenarios, args.repeats)
        result[f"batch256_{threads}_thread"] = batched(model, scenarios)
        onnx_model = OnnxNetwork(onnx_path, threads=threads)
        result[f"onnxruntime_single_{threads}_thread"] = single(onnx_model, scenarios, args.repeats)
        result[f"onnxruntime_batch256_{threads}_thread"] = batched_onnx(onnx_model, scenarios)
    if ks:
        from nnwarmstart.checkpoint import load_model

        baseline = load_model(args.baseline) if args.baseline else None
        result["hypotheses"] = hypothesis_rows(model, scenarios, ks, args.repeats, baseline=baseline)
        if baseline is not None:
            result["baseline"] = {"weights": args.baseline, "parameters": baseline.n_parameters,
                                  "network": baseline.config.__dict__}
    result["load_after"] = os.getloadavg()
    tmp.cleanup()
    print(f"PlannerNet {model.config} ({model.n_parameters:,} parameters, weights: {source})")
    print(f"OMP_WAIT_POLICY={os.environ.get('OMP_WAIT_POLICY')}; load average before {result['load_before'][0]:.2f}, after {result['load_after'][0]:.2f} (2 cores)")
    print("| backend | threads | single: median ms | single: p95 ms | batch 256: ms | batch 256: scenarios/s |")
    print("|---|---|---|---|---|---|")
    for backend, prefix in (("torch", ""), ("onnxruntime", "onnxruntime_")):
        for threads in (1, 2):
            s, b = result[f"{prefix}single_{threads}_thread"], result[f"{prefix}batch256_{threads}_thread"]
            print(f"| {backend} | {threads} | {s['median_ms']:.3f} | {s['p95_ms']:.3f} | {b['seconds'] * 1e3:.1f} | "
                  f"{b['scenarios_per_s']:.0f} |")
    if ks:
        h = result["hypotheses"]
        print("\n| backend | K | single, plan_hypotheses: median ms | ratio to K = 1 plan_local |")
        print("|---|---|---|---|")
        for backend in ("torch", "onnxruntime"):
            print(f"| {backend} | 1 (plan_local) | {h[f'{backend}_k1_plan_local_ms']:.3f} | 1.00 |")
            for k in ks:
                print(f"| {backend} | {k} | {h[f'{backend}_k{k}_plan_hypotheses_ms']:.3f} | {h[f'{backend}_k{k}_ratio']:.2f} |")
        if args.baseline:
            print(f"\n| backend | plan_hypotheses, these weights: median ms | baseline ({args.baseline}) | ratio |")
            print("|---|---|---|---|")
            for backend in ("torch", "onnxruntime"):
                print(f"| {backend} | {h[f'{backend}_weights_ms']:.3f} | {h[f'{backend}_baseline_ms']:.3f} | "
                      f"{h[f'{backend}_ratio_to_baseline']:.2f} |")
    rec.finish(result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
