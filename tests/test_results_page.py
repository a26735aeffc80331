"""``nnws report`` turns small synthetic results files into docs/results.md and the README's headline block."""

from __future__ import annotations

import json

import pytest

from eval.results_page import README_END, README_START, collect, page
from eval.run import summarize_rows, write_results
from nnwarmstart.cli import main
from nnwarmstart.errors import InputError
from nnwarmstart.machine import machine_info, write_json

MACHINE = {"cpu": "Test CPU 9000", "cores": 4, "usable_cores": 4, "memory_gb": 8.0, "os": "Linux",
           "python": "3.11.0", "nnwarmstart": "0.2.0", "versions": {"torch": "2.13.0", "casadi": "3.8.2",
                                                                       "onnxruntime": "1.20.0"}}


def rows(method_ok: dict[str, list[bool]], times: dict[str, float]) -> list[dict]:
    out = []
    for name, oks in method_ok.items():
        for i, ok in enumerate(oks):
            out.append({"scenario": i, "category": "parking" if i % 2 else "u_turn", "method": name,
                        "status": "solved" if ok else "failed", "feasible": ok, "reason": "" if ok else "collision",
                        "time_ms": times[name] + i, "iterations": 1, "length": 10.0, "max_abs_kappa": 0.1,
                        "continuity": "G6"})
    return out


def eval_run(tmp, folder, meta, oks, times):
    r = rows(oks, times)
    write_results(tmp / folder, r, summarize_rows(r, list(oks)), meta)


@pytest.fixture
def results(tmp_path):
    res = tmp_path / "results"
    eval_run(res, "eval", {"split": "test", "n": 4, "frame": "window", "command": "nnws eval --n 4 --out results/eval",
                           "machine": MACHINE},
             {"network": [True, True, False, True], "planner": [True] * 4, "bitstar-dubins": [True, False, False, False]},
             {"network": 2.0, "planner": 7.0, "bitstar-dubins": 50.0})
    eval_run(res, "eval_hard", {"split": "hard", "n": 2, "frame": "window", "command": "nnws eval --split hard --n 2",
                                "machine": MACHINE},
             {"network": [False, True], "planner": [True, True]}, {"network": 3.0, "planner": 12.0})
    eval_run(res, "eval_world_0.05", {"split": "test", "n": 2, "frame": "world", "resolution": 0.05,
                                      "command": "nnws eval --frame world --resolution 0.05 --n 2"},
             {"planner": [True, False]}, {"planner": 10.0})
    (res / "ablate").mkdir()
    (res / "ablate" / "ablation.json").write_text(json.dumps({
        "studies": {"(1) warm start": [{"setting": "network seed", "n": 4, "solved": 0.75, "time_ms_median": 15.0}]},
        "meta": {"command": "nnws ablate --n 4 --out results/ablate", "machine": MACHINE}}))
    write_json(res / "bench" / "planner.json", {"output": "machine: x\n| a | b |\n|---|---|\n| 1 | 2 |\nmedian 7.0 ms\n",
                                                 "median_ms": 7.0}, "bench_planner", "python benchmarks/bench_planner.py --n 5")
    (res / "unrelated.json").write_text("[1, 2]")
    return res


def test_collect_classifies_the_files(results):
    kinds = {r.path: r.kind for r in collect(results)}
    assert kinds == {"eval/summary.json": "eval", "eval_hard/summary.json": "eval",
                     "eval_world_0.05/summary.json": "eval", "ablate/ablation.json": "ablation",
                     "bench/planner.json": "benchmark"}
    with pytest.raises(InputError):
        collect(results / "nope")


def test_page_carries_figures_commands_and_machines(results):
    text = page(collect(results))
    head = text.split("## Headline")[1].split("## Evaluation runs")[0]
    lines = [line for line in head.splitlines() if line.startswith("|")]
    assert lines[0] == "| method | test (n = 4) | hard (n = 2) | test, world 0.05 m (n = 2) |"
    network = next(line for line in lines if line.startswith("| network"))
    assert "75.0 % (3.5 ms)" in network and "50.0 % (3.5 ms)" in network and network.endswith("| – |")
    planner = next(line for line in lines if line.startswith("| planner"))
    assert "100.0 % (8.5 ms)" in planner and "50.0 % (10.5 ms)" in planner
    assert any(line.startswith("| OMPL BIT*") and "25.0 %" in line for line in lines)
    assert not any("RRT-Connect" in line for line in lines)  # no run has it
    assert "`nnws eval --split hard --n 2`" in text and "Test CPU 9000, 4 cores, 8 GB" in text
    assert "torch 2.13.0, casadi 3.8.2, onnxruntime 1.20.0" in text
    assert "machine not recorded" not in head
    assert "### (1) warm start" in text and "75.0 %" in text.split("### (1) warm start")[1]
    bench = text.split("### bench_planner")[1]
    assert "`python benchmarks/bench_planner.py --n 5`" in bench and "| 1 | 2 |" in bench
    assert "```text\nmedian 7.0 ms\n```" in bench
    assert "nnws reachable --map examples/intersection.npy" in text.split("## Runs not found")[1]
    assert "--out results/eval\n" not in text.split("## Runs not found")[1]


def test_write_results_records_the_machine(tmp_path):
    r = rows({"network": [True]}, {"network": 1.0})
    write_results(tmp_path, r, summarize_rows(r, ["network"]), {"split": "test"})
    meta = json.loads((tmp_path / "summary.json").read_text())["meta"]
    assert meta["machine"]["cpu"] == machine_info()["cpu"] and meta["command"]
    assert meta["machine"]["versions"]["numpy"]


def test_nnws_report_writes_the_page_and_the_readme_block(results, tmp_path, capsys):
    readme = tmp_path / "README.md"
    readme.write_text(f"# x\n\n{README_START}\nold table\n{README_END}\n\nrest\n")
    assert main(["report", "--results", str(results), "--out", str(tmp_path / "docs"), "--readme", str(readme)]) == 0
    text = (tmp_path / "docs" / "results.md").read_text()
    assert text.startswith("# Results") and f"`nnws report --results {results}" in text
    new = readme.read_text()
    assert "old table" not in new and new.endswith("\n\nrest\n") and "| planner (`Planner.plan`) | 100.0 % (8.5 ms)" in new
    assert "measured on: Test CPU 9000" in new


def test_headline_takes_the_finest_world_run_and_every_split(results):
    eval_run(results, "eval_world_0.2", {"split": "test", "n": 2, "frame": "world", "resolution": 0.2},
             {"planner": [True, True]}, {"planner": 5.0})
    eval_run(results, "eval_city", {"split": "city", "n": 1, "frame": "window"}, {"planner": [True]}, {"planner": 4.0})
    from eval.results_page import headline

    table, runs = headline(collect(results))
    assert [r.title for r in runs] == ["test", "hard", "city", "test, world 0.05 m"]
    assert "| method | test (n = 4) | hard (n = 2) | city (n = 1) | test, world 0.05 m (n = 2) |" in table
    text = page(collect(results))
    assert "### test, world 0.2 m, 2 scenarios" in text  # every run keeps its own section


def test_a_benchmark_records_its_command_machine_and_output(tmp_path):
    import os
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).parents[1]
    target = tmp_path / "results" / "bench" / "scenarios.json"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(root), os.environ.get("PYTHONPATH", "")])}
    run = subprocess.run([sys.executable, "benchmarks/bench_scenarios.py", "--n", "5", "--json", str(target)],
                         cwd=root, env=env, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    assert run.stdout.startswith("machine: ")
    doc = json.loads(target.read_text())
    assert doc["benchmark"] == "bench_scenarios" and doc["machine"]["cores"] >= 1
    assert doc["command"] == f"python benchmarks/bench_scenarios.py --n 5 --json {target}"
    assert "5 scenarios in" in doc["output"] and "machine:" not in doc["output"]
    text = page(collect(tmp_path / "results"))
    assert "### bench_scenarios" in text and "5 scenarios in" in text


def test_headline_prefers_the_largest_run_of_a_split(results):
    eval_run(results, "a_small_test", {"split": "test", "n": 1, "frame": "window"}, {"planner": [False]}, {"planner": 1.0})
    from eval.results_page import headline

    _, runs = headline(collect(results))
    assert runs[0].path == "eval/summary.json"


def test_headline_leaves_out_runs_with_their_own_planner_settings_or_weights(results):
    eval_run(results, "a_hard_naive", {"split": "hard", "n": 50, "frame": "window",
                                       "planner": {"options": {}, "seeds": "naive"}},
             {"planner": [False] * 50}, {"planner": 1.0})
    eval_run(results, "a_hard_50ms", {"split": "hard", "n": 50, "frame": "window",
                                      "planner": {"options": {"budget_ms": 50.0}, "seeds": "network"}},
             {"planner": [False] * 50}, {"planner": 1.0})
    eval_run(results, "a_test_candidate", {"split": "test", "n": 90, "frame": "window", "weights": "runs/x/best.pt"},
             {"network": [True] * 90}, {"network": 1.0})  # another network's run: not the bundled figures
    eval_run(results, "eval_city", {"split": "city", "n": 3, "frame": "own", "planner": {"options": {}, "seeds": "network"}},
             {"planner": [True] * 3}, {"planner": 4.0})
    from eval.results_page import headline

    _, runs = headline(collect(results))
    assert [r.path for r in runs] == ["eval/summary.json", "eval_hard/summary.json", "eval_city/summary.json",
                                      "eval_world_0.05/summary.json"]
    assert runs[2].title == "city, own maps"
