"""The exact checker is safe under threads: several threads checking the same grid get the sequential verdicts.

Run in a subprocess, so that a crash fails the test instead of killing pytest.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap

SCRIPT = textwrap.dedent("""
    import sys, threading
    import numpy as np
    from eval import check_feasible
    from eval.collision import world_for
    from nnwarmstart.bspline import tree_path
    from nnwarmstart.footprint import Vehicle
    from nnwarmstart.geometry import Pose
    from nnwarmstart.grid import OccupancyGrid

    sys.setswitchinterval(1e-6)  # switch threads as often as possible
    V = Vehicle()
    rng = np.random.default_rng(0)
    occ = rng.random((128, 128)) < 0.003
    grid = OccupancyGrid(occ, 0.2, (-1.4, -12.8))
    poses = np.column_stack([rng.uniform(2, 20, 3000), rng.uniform(-10, 10, 3000), rng.uniform(-3, 3, 3000)])
    world = world_for(grid)
    seq_collides = world.collides(poses, V)
    seq_free = [world.pose_free(V, *p) for p in poses]
    seq_clear = [world.pose_clearance(V, *p) for p in poses[:300]]
    plans = [tree_path(Pose(0, 0, 0), Pose(float(x), float(y), 0.0), rng.uniform(-0.3, 0.3, 14))
             for x, y in zip(rng.uniform(8, 18, 12), rng.uniform(-4, 4, 12))]
    seq_plans = [check_feasible(p, grid, V, Pose(0, 0, 0), p.end_pose()).reasons for p in plans]
    assert 0.1 < seq_collides.mean() < 0.9, seq_collides.mean()
    bad = []

    def work(k):
        for rep in range(3):
            if not np.array_equal(world.collides(poses, V), seq_collides):
                bad.append((k, rep, "collides"))
            if [world.pose_free(V, *p) for p in poses] != seq_free:
                bad.append((k, rep, "pose_free"))
            if [world.pose_clearance(V, *p) for p in poses[:300]] != seq_clear:
                bad.append((k, rep, "clearance"))
            got = [check_feasible(p, grid, V, Pose(0, 0, 0), p.end_pose()).reasons for p in plans]
            if got != seq_plans:
                bad.append((k, rep, "check_feasible"))

    threads = [threading.Thread(target=work, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    print("mismatches:", bad)
    sys.exit(1 if bad else 0)
""")


def test_threads_checking_one_grid_agree_with_sequential_checks() -> None:
    proc = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
