"""Training throughput: samples per second of full training steps (forward, loss, backward, Adam)
for K hypotheses, and the time of one validation pass with the exact judge.

For each K of ``--ks`` and each thread count of ``--threads``: a network of the bundled architecture with K
hypotheses (weights started from the bundled ones with ``init_from_checkpoint``, as the fine-tuning
recipe does) trains ``--steps`` steps of ``--batch`` scenarios from ``--data`` (after one warm-up step);
the loss is :func:`nnwarmstart.losses.hypothesis_loss` with the given ``--select-samples`` and
``--score-target`` (K = 1: the plain loss). Then ``evaluate_model`` with the exact judge on ``--val``
scenarios of the same data: seconds per validation pass (best-scored, plus any-hypothesis where it fails).

    python benchmarks/bench_training.py --data DIR [--ks 1,4,8] [--threads 1,2] [--steps 4] [--batch 128]
                     [--select-samples 256|none] [--score-target loss|sdf] [--val 200] [--json OUT]

``DIR`` holds scenario shards (``nnws generate --n 600 --seed 777 --out DIR``). The machine load
(``os.getloadavg``) is printed beside the figures because the 2-core machine is shared.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import tempfile
import time

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # as `nnws` does, before torch loads

import torch  # noqa: E402

from nnwarmstart.losses import LossConfig, hypothesis_loss, planner_loss  # noqa: E402
from nnwarmstart.network import DEFAULT_WEIGHTS, PlannerNet  # noqa: E402
from nnwarmstart.training import PackedScenarios, evaluate_model, init_from_checkpoint, load_split  # noqa: E402
from nnwarmstart.machine import Recorder  # noqa: E402


def steps_per_second(net: PlannerNet, data: PackedScenarios, cfg: LossConfig, steps: int, batch: int) -> dict[str, float]:
    """Seconds per training step and samples per second over ``steps`` steps after a warm-up step."""
    opt = torch.optim.Adam(net.parameters(), lr=1e-4)
    n = len(data)
    times = []
    for s in range(steps + 1):
        idx = torch.arange(s * batch, (s + 1) * batch) % n
        b = data.batch(idx)
        t0 = time.perf_counter()
        if net.hypotheses > 1:
            phi, logits = net(b, hypotheses=True)
            loss = hypothesis_loss(net.hypothesis_control_points(b, phi), logits, b["sdf"], b["reference"], net.vehicle,
                                   cfg).total.mean()
        else:
            loss = planner_loss(net.control_points(b, net(b)), b["sdf"], b["reference"], net.vehicle, cfg).total.mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        if s:
            times.append(time.perf_counter() - t0)
    sec = sum(times) / len(times)
    return {"step_ms": 1e3 * sec, "samples_per_s": batch / sec}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", required=True, help="scenario shard directory")
    ap.add_argument("--ks", default="1,4,8", help="hypotheses K to time (default 1,4,8)")
    ap.add_argument("--threads", default="1,2", help="torch thread counts (default 1,2)")
    ap.add_argument("--steps", type=int, default=4, help="timed steps per setting (default 4)")
    ap.add_argument("--batch", type=int, default=128, help="batch size (default 128, the recipes')")
    ap.add_argument("--select-samples", default="256", help="LossConfig.select_samples, or 'none' (default 256)")
    ap.add_argument("--score-target", default="loss", choices=["loss", "sdf"], help="LossConfig.score_target")
    ap.add_argument("--val", type=int, default=200, help="validation scenarios for the exact-judge pass (0: skip)")
    ap.add_argument("--json", default=None, help="also write the figures to this JSON file")
    args = ap.parse_args(argv)
    rec = Recorder("bench_training", args.json)
    from nnwarmstart.commands.train import exact_judge

    data = load_split(args.data, progress=False, workers=1, cache_dir=None)
    select = None if args.select_samples.lower() == "none" else int(args.select_samples)
    cfg = LossConfig(select_samples=select, score_target=args.score_target)
    base = PlannerNet.default()
    result = {"load_before": os.getloadavg(), "batch": args.batch, "loss": dataclasses.asdict(cfg), "rows": []}
    print(f"{len(data)} scenarios from {args.data}; load average {os.getloadavg()[0]:.2f} (2 cores)")
    print("| K | threads | step ms | samples/s | validation s / 100 scenarios (exact judge) |")
    print("|---|---|---|---|---|")
    with tempfile.TemporaryDirectory():
        for threads in [int(v) for v in args.threads.split(",") if v.strip()]:
            torch.set_num_threads(threads)
            for k in [int(v) for v in args.ks.split(",") if v.strip()]:
                torch.manual_seed(0)
                net = PlannerNet.from_config(dataclasses.replace(base.config, hypotheses=k))
                net = init_from_checkpoint(net, DEFAULT_WEIGHTS, seed=0).train()
                row = {"k": k, "threads": threads, **steps_per_second(net, data, cfg, args.steps, args.batch)}
                if args.val:
                    sub = data.batch(torch.arange(min(args.val, len(data))))
                    val = PackedScenarios(sub["occupied"].numpy(), sub["sdf"].numpy(), sub["goal"], sub["kappa0"],
                                          sub["reference"], sub["category"])
                    t0 = time.perf_counter()
                    ev = evaluate_model(net, val, cfg, exact_judge())
                    row["val_s_per_100"] = 100 * (time.perf_counter() - t0) / len(val)
                    row["val_accuracy"], row["val_accuracy_any"] = ev.accuracy, ev.accuracy_any
                result["rows"].append(row)
                print(f"| {k} | {threads} | {row['step_ms']:.0f} | {row['samples_per_s']:.0f} | "
                      f"{row.get('val_s_per_100', float('nan')):.2f} |", flush=True)
    result["load_after"] = os.getloadavg()
    print(f"load average after {result['load_after'][0]:.2f}")
    rec.finish(result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
