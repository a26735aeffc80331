"""Choose between maneuver-network checkpoints on validation problems, with the exact checker.

Usage: ``python benchmarks/select_maneuver_weights.py CHECKPOINT [CHECKPOINT ...] [--n 1000] [--out DIR]
[--export FILE]``

``nnws train-maneuver`` keeps the ``best.pt`` of its fast SDF judgement on 200 validation scenarios; two
checkpoints of one run can differ by more than those 200 tell, and the SDF judgement is not the exact
checker. This script judges each given checkpoint (``bundled``: ``nnwarmstart/data/maneuver_default.pt``)
as the evaluation's ``network-reverse`` method does (the best-scored maneuver alone, the exact checker
:func:`eval.feasibility.check_feasible`; and any of its patterns) on the first ``--n`` validation problems
of the maneuver training (``nnwarmstart.training.maneuver.training_scenario(VAL_SEED, i)``: seed 6262, drawn
as the training scenarios are, neither the training seed nor the ``parking`` split's), overall and per
family, so that the choice never looks at the split it is judged on. Writes ``DIR/selection.json`` and
``DIR/selection.md`` and prints the table; the checkpoint with the highest share alone is marked, and
``--export FILE`` writes it there without its optimizer state (a training run's ``last.pt`` keeps Adam's
moments for ``--resume``: three times the weights), its metadata and the selection's figures kept.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np


def _problems(n: int, progress: bool) -> list:
    from tqdm import tqdm

    from nnwarmstart.training.maneuver import VAL_SEED, training_scenario

    return [training_scenario(VAL_SEED, i) for i in tqdm(range(n), desc="validation problems (seed 6262)",
                                                         disable=not progress)]


def judge(path: str, problems: list, progress: bool = True) -> dict:
    """Share of ``problems`` whose best-scored maneuver (``alone``) and any of whose maneuvers (``any``)
    the exact checker accepts, overall and per family, for the checkpoint at ``path``."""
    from tqdm import tqdm

    from eval.feasibility import check_feasible
    from nnwarmstart.footprint import Vehicle
    from nnwarmstart.maneuver_net import ManeuverNet, load_maneuver_model

    net = ManeuverNet.default() if path == "bundled" else load_maneuver_model(path)
    vehicle = Vehicle()
    alone, any_ok, family = [], [], []
    t0 = time.perf_counter()
    for sc in tqdm(problems, desc=Path(path).name, disable=not progress):
        proposals = net.propose(sc.grid, sc.start, sc.goal)
        ok = [check_feasible(m, sc.grid, vehicle, sc.start, sc.goal).ok for m, _ in proposals]
        alone.append(bool(ok and ok[0]))
        any_ok.append(any(ok))
        family.append(sc.category)
    fams = sorted(set(family))
    by = {f: float(np.mean([a for a, g in zip(alone, family) if g == f])) for f in fams}
    return {"checkpoint": path, "n": len(problems), "alone": float(np.mean(alone)), "any": float(np.mean(any_ok)),
            "by_family_alone": by, "seconds": time.perf_counter() - t0}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("checkpoints", nargs="+", help="maneuver checkpoints to compare (bundled: the installed weights)")
    ap.add_argument("--n", type=int, default=1000, help="validation problems (default 1000)")
    ap.add_argument("--out", default="results/maneuver_selection", help="output folder")
    ap.add_argument("--export", metavar="FILE", help="write the chosen checkpoint here, weights and metadata only")
    ap.add_argument("--quiet", action="store_true", help="no progress bars")
    args = ap.parse_args(argv)
    if args.n < 1:
        ap.error("--n must be positive")
    for c in args.checkpoints:
        if c != "bundled" and not Path(c).is_file():
            ap.error(f"no checkpoint file {c}")
    problems = _problems(args.n, not args.quiet)
    rows = [judge(c, problems, not args.quiet) for c in args.checkpoints]
    best = max(range(len(rows)), key=lambda i: rows[i]["alone"])
    fams = sorted(rows[0]["by_family_alone"])
    lines = ["| checkpoint | alone | any of its patterns | " + " | ".join(fams) + " |",
             "|---" * (3 + len(fams)) + "|"]
    for i, r in enumerate(rows):
        mark = " (chosen)" if i == best else ""
        lines.append(f"| `{r['checkpoint']}`{mark} | {100 * r['alone']:.1f} % | {100 * r['any']:.1f} % | "
                     + " | ".join(f"{100 * r['by_family_alone'][f]:.0f}" for f in fams) + " |")
    table = "\n".join(lines)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    from nnwarmstart.machine import run_record

    command = "python benchmarks/select_maneuver_weights.py " + " ".join(sys.argv[1:] if argv is None else argv)
    (out / "selection.json").write_text(json.dumps({"benchmark": "maneuver_selection", "n": args.n, "rows": rows,
                                                    "chosen": rows[best]["checkpoint"], "output": table,
                                                    **run_record(command)}, indent=1))
    (out / "selection.md").write_text(f"Network alone on {args.n} validation problems (seed 6262), exact checker\n\n"
                                      f"{table}\n")
    print(table)
    if args.export:
        print(f"wrote {_export(rows[best], args.n, args.export)}")
    return 0


def _export(row: dict, n: int, path: str) -> Path:
    """The checkpoint of ``row`` at ``path``: its weights and metadata, the selection's figures added."""
    from nnwarmstart.checkpoint_format import load_checkpoint
    from nnwarmstart.maneuver_net import DEFAULT_MANEUVER_WEIGHTS, load_maneuver_model, save_maneuver_model

    source = DEFAULT_MANEUVER_WEIGHTS if row["checkpoint"] == "bundled" else Path(row["checkpoint"])
    meta = dict(load_checkpoint(source)["meta"])
    meta["selection"] = {"validation_problems": n, "seed": 6262, "alone": row["alone"], "any": row["any"]}
    return save_maneuver_model(path, load_maneuver_model(source), meta)


if __name__ == "__main__":
    raise SystemExit(main())
