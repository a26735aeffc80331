"""Throughput of the public planning API: ``Planner.plan`` one by one against ``plan_batch``.

Both refine every problem; ``plan_batch`` runs the network here, then refines on ``--workers``
persistent processes (started by a warm-up call before the clock starts). Prints per-call times of ``plan`` (median, p95 of ``total_ms``; and of this thread's CPU time, which a
shared machine disturbs less), the CPU time of ``plan(refine=False)`` with the hypotheses ordered by the
footprint test (``PlannerOptions.rank_hypotheses``, the default) and in score order (the test's cost is
the difference), and problems per second of both, with the machine load (the 2-core machine may be shared).

    .venv/bin/python benchmarks/bench_planner.py [--n 200] [--workers 2] [--weights FILE]
        [--backend auto|torch|onnxruntime] [--json OUT]

``--backend onnxruntime`` exports the network (``nnwarmstart.onnx_backend.export_onnx``) to a temporary
file first and plans with ``Planner(backend="onnxruntime", model=...)``, the deployment configuration;
``--backend auto`` (the default) is ``Planner``'s default (onnxruntime on the cached export where it is
installed, else torch; the output's ``backend`` says which ran); ``--backend torch`` forces torch.
"""

from __future__ import annotations

import argparse
import json
import os
import time

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # as `nnws` does, before torch loads

import numpy as np  # noqa: E402

from nnwarmstart import Planner, PlannerOptions  # noqa: E402
from nnwarmstart.scenarios import SPLITS, generate  # noqa: E402
from nnwarmstart.machine import Recorder  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=200, help="test scenarios (default 200)")
    ap.add_argument("--workers", type=int, default=2, help="processes for plan_batch (default 2)")
    ap.add_argument("--weights", default=None, help="network checkpoint (default: bundled)")
    ap.add_argument("--backend", default="auto", choices=["auto", "torch", "onnxruntime"],
                    help="the network's runtime (default auto, Planner's default: onnxruntime on the cached "
                         "export where installed, else torch; onnxruntime exports the network first)")
    ap.add_argument("--json", default=None, help="also write the figures to this JSON file")
    args = ap.parse_args()
    rec = Recorder("bench_planner", args.json)
    from nnwarmstart.network import PlannerNet

    if args.weights:
        from nnwarmstart.checkpoint import load_model

        network = load_model(args.weights)
    else:
        network = PlannerNet.default()
    if args.backend == "onnxruntime":
        import tempfile
        from pathlib import Path

        from nnwarmstart.onnx_backend import export_onnx

        model = export_onnx(network, Path(tempfile.mkdtemp()) / "planner.onnx")
        planner = Planner(backend="onnxruntime", model=model)
    else:
        planner = Planner(network=network, backend=args.backend)
    scenarios = generate(args.n, SPLITS["test"][0])
    problems = [(s.grid, s.start, s.goal) for s in scenarios]
    planner.plan(*problems[0])  # warm up torch and the solver
    planner.plan_batch(problems[:2 * args.workers], workers=args.workers)  # start the worker processes
    t0 = time.perf_counter()
    singles, cpu = [], []
    for p in problems:
        c0 = time.thread_time()
        singles.append(planner.plan(*p))
        cpu.append((time.thread_time() - c0) * 1e3)
    single_s = time.perf_counter() - t0
    unranked = Planner(planner.vehicle, planner.network, planner.refiner, PlannerOptions(rank_hypotheses=False),
                       backend=planner.backend, maneuver_network=None)
    network_cpu, unranked_cpu = [], []
    for p in problems:  # interleaved, so machine load hits both alike
        for who, times in ((planner, network_cpu), (unranked, unranked_cpu)):
            c0 = time.thread_time()
            who.plan(*p, refine=False)
            times.append((time.thread_time() - c0) * 1e3)
    t0 = time.perf_counter()
    batch = planner.plan_batch(problems, workers=args.workers)
    batch_s = time.perf_counter() - t0
    total = np.array([r.total_ms for r in singles])
    out = {
        "n": args.n, "workers": args.workers, "backend": f"{args.backend} ({planner.backend})", "load": os.getloadavg()[0],
        "plan_total_ms_median": float(np.median(total)), "plan_total_ms_p95": float(np.percentile(total, 95)),
        "plan_network_ms_median": float(np.median([r.network_ms for r in singles])),
        "plan_refine_ms_median": float(np.median([r.refine_ms for r in singles])),
        "plan_cpu_ms_median": float(np.median(cpu)), "plan_cpu_ms_p95": float(np.percentile(cpu, 95)),
        "plan_refine_false_cpu_ms_median": float(np.median(network_cpu)),
        "plan_refine_false_score_order_cpu_ms_median": float(np.median(unranked_cpu)),
        "plan_per_s": args.n / single_s, "plan_batch_per_s": args.n / batch_s,
        "refined_share": float(np.mean([r.status == "refined" for r in singles])),
        "batch_status_equal": float(np.mean([a.status == b.status for a, b in zip(singles, batch)])),
    }
    planner.close()  # stop the workers before the interpreter exits
    for k, v in out.items():
        print(f"{k:>24}: {v:.3f}" if isinstance(v, float) else f"{k:>24}: {v}")
    rec.finish(out)


if __name__ == "__main__":
    main()
