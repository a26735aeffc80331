"""``nnws train-maneuver``: train the learned reversing seed (:class:`nnwarmstart.maneuver_net.ManeuverNet`)."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "train-maneuver", help="train the network that proposes maneuvers with cusps",
        description="Train ManeuverNet (one maneuver per direction pattern: by default forward-reverse, "
                    "forward-reverse-forward, forward-reverse-forward-reverse; see --cusps) with the paper's loss "
                    "per segment, winner-takes-all over the "
                    "patterns, on parking scenarios drawn from training seeds other than the evaluation split's. "
                    "Draws the scenarios once into DIR (or --data-dir), then writes DIR/best.pt (best validation rate "
                    "of the fast SDF judgement), DIR/last.pt (for --resume), DIR/history.csv and DIR/config.json. "
                    "benchmarks/select_maneuver_weights.py chooses between checkpoints with the exact checker on "
                    "1,000 validation problems. The recipe of the bundled nnwarmstart/data/maneuver_default.pt is in "
                    "docs/reversing.md.")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder for checkpoints and logs")
    p.add_argument("--data-dir", default=None, metavar="DIR", help="where the drawn scenarios are stored (default: --out)")
    p.add_argument("--n-train", type=int, default=4000, metavar="N", help="training scenarios (default 4000)")
    p.add_argument("--n-val", type=int, default=200, metavar="N", help="validation scenarios (default 200)")
    p.add_argument("--steps", type=int, default=12000, metavar="N", help="optimizer steps (default 12000)")
    p.add_argument("--batch", type=int, default=48, metavar="B", help="scenarios per step (default 48)")
    p.add_argument("--lr", type=float, default=5e-4, help="Adam learning rate (default 5e-4)")
    p.add_argument("--seed", type=int, default=0, help="seed of the weights, the batches and the mirroring (default 0)")
    p.add_argument("--checkpoint-every", type=int, default=250, metavar="N",
                   help="validate and write last.pt every N steps (default 250)")
    p.add_argument("--no-init-forward", action="store_true",
                   help="start the map encoder from random weights instead of the bundled forward network's")
    p.add_argument("--cosine", action="store_true", help="let the learning rate fall to 0 along a cosine over the steps")
    p.add_argument("--init", type=str, default=None, metavar="FILE",
                   help="start from the weights of this maneuver checkpoint (continue a finished run in a new folder)")
    p.add_argument("--exclude", action="append", default=[], metavar="FAMILY",
                   help="leave this parking family out of training and validation (repeatable; a held-out family)")
    p.add_argument("--length-weight", type=float, default=0.0, metavar="W",
                   help="add W times each maneuver's length [m] to its loss (shorter maneuvers; default 0: off)")
    p.add_argument("--track-weight", type=float, default=0.0, metavar="W",
                   help="add W times the mean distance [m] of each maneuver from the reference maneuver's path to "
                        "its loss (default 0: off)")
    p.add_argument("--kappa-margin", type=float, default=0.0, metavar="F",
                   help="train the curvature term against (1 - F) times the vehicle's curvature limit, so that near "
                        "misses of the limit fall inside it (default 0: the vehicle's limit)")
    p.add_argument("--sdf-margin", type=float, default=None, metavar="M",
                   help="clearance target [m] of the loss' SDF hinge on the footprint outline (default: the loss' "
                        "0.05 m); a larger one keeps maneuvers further from obstacles, nearer the refiner's margins")
    p.add_argument("--boost", action="append", default=[], metavar="FAMILY",
                   help="draw this parking family's training scenarios --boost-factor times as often (repeatable)")
    p.add_argument("--boost-factor", type=float, default=3.0, metavar="F",
                   help="how much more often the --boost families are drawn (default 3)")
    p.add_argument("--cusps", default=None, metavar="N,N,...",
                   help="the cusp counts of the direction patterns, each starting forward and changing direction at "
                        "every cusp (e.g. 1,2,3,4 adds forward-reverse-forward-reverse-forward; default: --init's "
                        "patterns, else 1,2,3); an --init with fewer patterns is grown, its weights copied")
    p.add_argument("--warmup-steps", type=int, default=0, metavar="N",
                   help="for the first N steps the patterns --init lacks get their full loss on every scenario, not "
                        "only where they win the winner-takes-all, training their heads alone (default 0)")
    p.add_argument("--device", default="cpu", help="torch device: cpu (default) or cuda")
    p.add_argument("--threads", type=int, default=1, metavar="N", help="torch CPU threads (default 1)")
    p.add_argument("--max-minutes", type=float, default=None, metavar="M",
                   help="stop after M minutes of training, validate and checkpoint (continue with --resume)")
    p.add_argument("--resume", action="store_true", help="continue from DIR/last.pt (the settings must match)")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import torch

    from ..maneuver_net import alternating_patterns
    from ..training.maneuver import ManeuverTrainConfig, train_maneuver

    torch.set_num_threads(max(1, args.threads))
    cfg = ManeuverTrainConfig(n_train=args.n_train, n_val=args.n_val, steps=args.steps, batch=args.batch, lr=args.lr,
                              seed=args.seed, init_forward=not args.no_init_forward,
                              checkpoint_every=args.checkpoint_every, cosine=args.cosine, init=args.init,
                              exclude=tuple(args.exclude), length_weight=args.length_weight,
                              track_weight=args.track_weight, kappa_margin=args.kappa_margin,
                              sdf_margin=args.sdf_margin,
                              boost=tuple(args.boost), boost_factor=args.boost_factor,
                              patterns=None if args.cusps is None else
                              alternating_patterns([c for c in args.cusps.split(",") if c.strip()]),
                              warmup_steps=args.warmup_steps)
    best = train_maneuver(args.out, cfg, device=args.device, resume=args.resume, max_minutes=args.max_minutes,
                          progress=not args.quiet, data_dir=args.data_dir)
    print(f"best checkpoint -> {best}")
    return 0
