"""Threads and worker processes: one planner shared by several threads gives exactly the sequential results.

Each check runs in a subprocess, so that a crash (the segmentation fault a shared IPOPT instance caused)
fails the test instead of killing pytest.
"""

import os
import subprocess
import sys
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# problems: 20 synthetic local windows (shared grid objects, so the refiner's field cache is hit from several
# threads) and 10 of them moved into a world frame (the planner resamples the window on every call)
PROBLEMS = """
import numpy as np
from synthetic_scenarios import make_scenarios
from nnwarmstart import OccupancyGrid, Pose

grids, goals, k0s, _ = make_scenarios(20, 11)
problems = [(g, Pose(0.0, 0.0, 0.0, float(k)), Pose(*goal)) for g, goal, k in zip(grids, goals, k0s)]
for g, goal, k in list(zip(grids, goals, k0s))[:10]:
    dx, dy = 40.0, -6.0  # whole cells: the world window is the same map
    world = OccupancyGrid(g.occupied, g.resolution, (g.origin[0] + dx, g.origin[1] + dy))
    problems.append((world, Pose(dx, dy, 0.0, float(k)), Pose(goal[0] + dx, goal[1] + dy, goal[2])))


def in_threads(count, work):
    # run work(k) for k < count in as many threads at once; the exceptions they raised, as reprs
    import threading

    errors = []

    def guarded(k):
        try:
            work(k)
        except BaseException as exc:
            errors.append(repr(exc))

    threads = [threading.Thread(target=guarded, args=(k,)) for k in range(count)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    return errors
"""


def _run(body: str, timeout: float = 600.0) -> str:
    script = textwrap.dedent(PROBLEMS) + textwrap.dedent(body)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), str(ROOT / "tests")])}
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=timeout, env=env,
                          cwd=ROOT)
    assert proc.returncode == 0, f"exit {proc.returncode}\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    return proc.stdout


def test_threads_equal_sequential():
    out = _run("""
        from nnwarmstart import Planner

        planner = Planner.default()
        LIMIT = 20000.0  # generous: every solve ends on convergence or the iteration cap, never on the clock
        BUDGET = 100000.0
        order = [[(7 * k + i) % len(problems) for i in range(30)] for k in range(4)]

        def key(r):
            return (r.status, r.seed_source, r.refine_status, r.iterations, r.poses.tobytes(),
                    r.network_path.control_points.tobytes())

        sequential = [[key(planner.plan(*problems[j], time_limit_ms=LIMIT, budget_ms=BUDGET)) for j in seq] for seq in order]
        threaded = [[None] * 30 for _ in order]

        def work(k):
            for i, j in enumerate(order[k]):
                threaded[k][i] = key(planner.plan(*problems[j], time_limit_ms=LIMIT, budget_ms=BUDGET))

        errors = in_threads(4, work)
        assert not errors, errors
        diff = sum(a != b for s, t in zip(sequential, threaded) for a, b in zip(s, t))
        assert diff == 0, f"{diff} of 120 plans differ"
        statuses = {s[0] for seq in sequential for s in seq}
        print("OK", sorted(statuses), "instances", len(planner.refiner._solvers))
    """)
    assert out.startswith("OK"), out
    assert "refined" in out  # the plans are not all trivial failures


def test_plan_batch_workers_equal_plan():
    out = _run("""
        import threading
        from nnwarmstart import Planner

        LIMIT, BUDGET = 20000.0, 100000.0
        with Planner.default() as planner:
            single = [planner.plan(*p, time_limit_ms=LIMIT, budget_ms=BUDGET) for p in problems]
            batch = planner.plan_batch(problems, time_limit_ms=LIMIT, workers=2, budget_ms=BUDGET)
            # a second call reuses the same pool; two threads at once share it without crossing results
            got = {}
            threads = [threading.Thread(target=lambda k=k: got.__setitem__(k, planner.plan_batch(
                problems[k::2], time_limit_ms=LIMIT, workers=2, budget_ms=BUDGET))) for k in range(2)]
            for t in threads:
                t.start()
            for t in threads:
                t.join()
            pool = planner._pools.pool(2)
        assert pool._shutdown_thread
        for name, results, ref in (("batch", batch, single), ("thread0", got[0], single[0::2]),
                                   ("thread1", got[1], single[1::2])):
            assert len(results) == len(ref), name
            for a, b in zip(results, ref):
                assert (a.status, a.seed_source, a.refine_status, a.iterations) == \
                    (b.status, b.seed_source, b.refine_status, b.iterations), name
                assert (a.poses == b.poses).all(), name
        try:
            planner.plan_batch(problems[:2], workers=2)
        except Exception as exc:
            print("closed:", type(exc).__name__)
        print("OK", sorted({r.status for r in single}))
    """)
    assert "closed: InputError" in out
    assert "OK" in out and "refined" in out


def test_refiner_threads_equal_sequential_and_pool_stays_bounded():
    out = _run("""
        import threading
        from nnwarmstart.bspline import tree_path
        from optimizer import Refiner

        refiner = Refiner()
        seeds = [tree_path(s, g, np.zeros(14)) for _, s, g in problems[:20]]
        # two time limits, both far above any solve here: the same instances serve both
        jobs = [(k % 20, 20000.0 if k % 3 else 30000.0) for k in range(48)]

        def key(r):
            return (r.status, r.ipopt_status, r.iterations, r.path.control_points.tobytes())

        def solve(k, limit):
            g, s, goal = problems[k]
            return key(refiner.refine(g, s, goal, seeds[k], time_limit_ms=limit))

        sequential = [solve(*j) for j in jobs]
        threaded = [None] * len(jobs)

        def work(t):
            for i in range(t, len(jobs), 4):
                threaded[i] = solve(*jobs[i])

        threads = [threading.Thread(target=work, args=(t,)) for t in range(4)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        assert threaded == sequential, sum(a != b for a, b in zip(threaded, sequential))
        before = len(refiner._solvers)
        assert before <= 4  # one per concurrent call at most
        for limit in range(1, 12):
            refiner.refine(*problems[0], seeds[0], time_limit_ms=1000.0 + limit)
        assert len(refiner._solvers) == before  # a new limit builds no instance
        print("OK", sorted({s[0] for s in sequential}))
    """)
    assert "OK" in out and "solved" in out


def test_reversing_plans_in_threads_equal_sequential():
    # the reversing stage shared by two threads: the learned seed's network and verification, the reversing
    # search and the multi-segment refiner (its own IPOPT instances); budgets far above what any plan needs
    out = _run("""
        from eval.feasibility import check_feasible
        from nnwarmstart import Planner
        from nnwarmstart.footprint import Vehicle
        from nnwarmstart.planner import PlannerOptions
        from nnwarmstart.scenarios.parking import PARKING_SEED, parking_scenario

        scenes = [parking_scenario(PARKING_SEED, k) for k in range(9)]  # one of each family
        opts = PlannerOptions(refine_reverse=True, budget_clock="work", reverse_budget_ms=20000.0)
        planner = Planner.default(opts)

        def key(r):
            return (r.status, r.seed_source, r.cusps)

        sequential = [planner.plan(s.grid, s.start, s.goal) for s in scenes]
        threaded = [[None] * len(scenes) for _ in range(2)]

        def work(k):
            for i in range(len(scenes)):
                j = (i + 4 * k) % len(scenes)
                threaded[k][j] = planner.plan(scenes[j].grid, scenes[j].start, scenes[j].goal)

        errors = in_threads(2, work)
        assert not errors, errors
        for k in range(2):
            assert [key(r) for r in threaded[k]] == [key(r) for r in sequential], k
            for r, s in zip(threaded[k], scenes):
                assert r.status != "failed" and check_feasible(r.plan, s.grid, Vehicle(), s.start, s.goal).ok
        print("OK", sorted({r.seed_source for r in sequential}))
    """)
    assert "OK" in out and "network_reverse" in out and "reverse_search" in out
