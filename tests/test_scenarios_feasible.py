"""Every generated reference path passes the evaluator's exact feasibility judge (docs/design.md §7)."""

from __future__ import annotations

import pytest

from nnwarmstart import Vehicle
from nnwarmstart.scenarios import SPLITS, generate

feasibility = pytest.importorskip("eval.feasibility")


def test_references_of_the_test_split_are_feasible() -> None:
    seed, _ = SPLITS["test"]
    vehicle = Vehicle()
    failures = []
    for s in generate(300, seed):
        verdict = feasibility.check_feasible(s.reference, s.grid, vehicle, s.start, s.goal)
        if not verdict.ok:
            failures.append((s.category, verdict.reasons))
    assert failures == []
