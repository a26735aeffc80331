"""Hypothesis: the checker's collision verdict agrees with an independent shapely computation on random
paths and maps (the cases of ``benchmarks/bench_checker_agreement.py``, which runs 5,000 of them)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

from hypothesis import given, settings
from hypothesis import strategies as st

from nnwarmstart.collision import CONTACT_TOLERANCE

_SPEC = importlib.util.spec_from_file_location(
    "bench_checker_agreement", Path(__file__).resolve().parents[1] / "benchmarks" / "bench_checker_agreement.py")
bench = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(bench)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_checker_agrees_with_shapely_on_random_paths_and_maps(k: int) -> None:
    row = bench.judge(12345, k)
    truth = row["d_true"] <= CONTACT_TOLERANCE
    # never accepts what the true motion hits; rejects a free case only near contact (the sweep allowance)
    assert not (truth and not row["checker"]), row
    assert row["checker"] == truth or row["d_true"] <= max(0.002, 2.0 * row["allowance"]), row
    if not 0.5 * CONTACT_TOLERANCE <= row["d_rule"] <= 3 * CONTACT_TOLERANCE:
        assert row["checker"] == (row["d_rule"] <= CONTACT_TOLERANCE), row
