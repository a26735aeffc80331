"""``nnws train``: train the planner network from a YAML config, judging validation accuracy exactly.

A command is a facade, so it may join the core with ``eval``: it hands the training loop a judge that
runs the exact feasibility checker of docs/design.md §7 on every validation plan.
"""

from __future__ import annotations

import argparse
from typing import Any, Mapping


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "train", help="train the planner network",
        description="Train PlannerNet with the paper's loss (Adam, lr 5e-4, batch 128 by default) on the scenario "
                    "shards named in the config. Per epoch it logs train loss, validation loss and validation "
                    "accuracy (exact checker of docs/design.md §7) to DIR/history.csv and DIR/learning_curve.png, keeps "
                    "DIR/best.pt (best validation accuracy) and DIR/last.pt (every epoch and every "
                    "checkpoint_every steps, for --resume) and, once every epoch has run, DIR/final.pt (the last "
                    "epoch's weights without the optimizer state). Data parallel on N processes: "
                    "torchrun --nproc_per_node N -m nnwarmstart train ... (gloo on CPU, NCCL with --device cuda; "
                    "rank 0 validates, logs and writes the checkpoints).")
    p.add_argument("--config", required=True, metavar="FILE", help="YAML config with sections data, network, loss, training "
                   "(see configs/default.yaml)")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder for checkpoints and logs")
    p.add_argument("--device", default="cpu", help="torch device: cpu (default) or cuda (under torchrun: one GPU per "
                   "local rank)")
    p.add_argument("--resume", action="store_true", help="continue from DIR/last.pt (the config must match)")
    p.add_argument("--max-minutes", type=float, default=None, metavar="M",
                   help="wall-clock budget: stop after M minutes, validate and checkpoint (overrides the config)")
    p.add_argument("--epochs", type=int, default=None, metavar="E", help="number of epochs (overrides the config)")
    p.add_argument("--train-limit", type=int, default=None, metavar="N", help="use only the first N training scenarios")
    p.add_argument("--val-limit", type=int, default=None, metavar="N", help="use only the first N validation scenarios")
    p.add_argument("--judge", choices=("exact", "sdf"), default="exact",
                   help="validation accuracy by the exact checker of eval (default) or the fast SDF judgement")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=run)


def exact_judge() -> Any:
    """A judge for :func:`nnwarmstart.training.train` that runs ``eval.check_feasible`` per scenario."""
    import numpy as np
    import torch

    from eval import check_feasible

    from ..bspline import BSplinePath
    from ..footprint import Vehicle
    from ..geometry import Pose
    from ..grid import LOCAL_RESOLUTION, OccupancyGrid
    from ..losses import LOCAL_ORIGIN

    vehicle = Vehicle()

    def judge(ctrl: torch.Tensor, batch: Mapping[str, torch.Tensor]) -> torch.Tensor:
        ok = []
        goal = batch["goal"].double().numpy()
        kappa0 = batch["kappa0"].double().numpy()
        occ = batch["occupied"].numpy()
        for i in range(ctrl.shape[0]):
            grid = OccupancyGrid(occ[i].astype(bool), LOCAL_RESOLUTION, LOCAL_ORIGIN)
            verdict = check_feasible(BSplinePath(ctrl[i].numpy()), grid, vehicle, Pose(0.0, 0.0, 0.0, float(kappa0[i])),
                                     Pose(*(float(v) for v in goal[i])))
            ok.append(verdict.ok)
        return torch.from_numpy(np.array(ok, dtype=bool))

    return judge


def run(args: argparse.Namespace) -> int:
    import os

    from ..training import TrainConfig, train

    config = TrainConfig.load(args.config)
    overrides: dict[str, Any] = {}
    if args.max_minutes is not None:
        overrides["max_minutes"] = args.max_minutes
    if args.epochs is not None:
        overrides["epochs"] = args.epochs
    if args.train_limit is not None:
        overrides["train_limit"] = args.train_limit
    if args.val_limit is not None:
        overrides["val_limit"] = args.val_limit
    config = config.with_overrides(**overrides)
    judge = exact_judge() if args.judge == "exact" else None
    result = train(config, args.out, device=args.device, resume=args.resume, judge=judge,
                   progress=not args.quiet, judge_name=args.judge)
    if int(os.environ.get("RANK", "0")) != 0:
        return 0  # rank 0 reports for a data-parallel run
    last = result.history[-1] if result.history else {}
    print(f"best validation accuracy {100 * result.best_accuracy:.1f}% ({args.judge} judge) -> {result.best_path}")
    if last:
        print(f"last epoch {last['epoch']}: val loss {last['val_loss']:.4g}, val accuracy {100 * last['val_accuracy']:.1f}%")
    if not result.finished:
        print(f"stopped by the time budget; continue with --resume (checkpoint {result.last_path})")
    return 0
