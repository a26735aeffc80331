"""``nnws report``: ``docs/results.md`` regenerated from the results files the commands and benchmarks wrote."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "report", help="write docs/results.md from the results files of nnws eval/ablate/reachable and the benchmarks",
        description="Read every results file under --results (summary.json of nnws eval and nnws reachable, "
                    "ablation.json of nnws ablate, the JSON files the scripts under benchmarks/ write with --json) "
                    "and write OUT/results.md: a headline table (test, hard, world frames beside the OMPL rows), "
                    "every run's tables, each with the command that produced it and the machine that measured it, "
                    "and the commands of the runs it did not find.")
    p.add_argument("--results", default="results", help="folder the runs wrote into (default results)")
    p.add_argument("--out", default="docs", help="folder of results.md (default docs)")
    p.add_argument("--readme", default=None, metavar="FILE",
                   help="also replace the headline block of this README (between its headline-results markers)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from eval.results_page import collect, update_readme, write_page

    command = getattr(args, "command_line", "nnws report")
    target = write_page(args.results, args.out, None, command)
    records = collect(args.results)
    print(f"wrote {target} from {len(records)} results file(s) under {args.results}")
    if args.readme is not None:
        done = update_readme(args.readme, records)
        print(f"{'updated' if done else 'left unchanged (no headline markers or no eval run)'}: {args.readme}")
    return 0
