"""The maneuver checkpoint selection (benchmarks/select_maneuver_weights.py): it judges checkpoints on the
training's validation problems with the exact checker, picks the best alone, and exports the chosen one
without its optimizer state, the weights unchanged."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest
import torch

from nnwarmstart.maneuver_net import DEFAULT_MANEUVER_WEIGHTS, ManeuverNet, load_maneuver_model, save_maneuver_model

_SPEC = importlib.util.spec_from_file_location(
    "select_maneuver_weights", Path(__file__).resolve().parents[1] / "benchmarks" / "select_maneuver_weights.py")
select = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(select)

pytestmark = pytest.mark.skipif(not DEFAULT_MANEUVER_WEIGHTS.is_file(), reason="no bundled maneuver network")


def test_the_selection_picks_the_better_checkpoint_and_exports_its_weights(tmp_path):
    # a network with its weights scrambled proposes nothing feasible: the bundled one must win
    bundled = ManeuverNet.default()
    broken = ManeuverNet.from_config(bundled.config, vehicle=bundled.vehicle)
    with torch.no_grad():
        for p in broken.parameters():
            p.normal_(0.0, 3.0, generator=torch.Generator().manual_seed(0))
    optimizer = torch.optim.Adam(broken.parameters())
    save_maneuver_model(tmp_path / "broken.pt", broken, {"step": 1}, optimizer)
    out = tmp_path / "sel"
    assert select.main([str(tmp_path / "broken.pt"), "bundled", "--n", "9", "--out", str(out), "--quiet",
                        "--export", str(tmp_path / "chosen.pt")]) == 0
    record = json.loads((out / "selection.json").read_text())
    rows = {r["checkpoint"]: r for r in record["rows"]}
    assert record["chosen"] == "bundled" and record["benchmark"] == "maneuver_selection"
    assert rows["bundled"]["alone"] > rows[str(tmp_path / "broken.pt")]["alone"]
    assert 0.0 <= rows["bundled"]["alone"] <= rows["bundled"]["any"] <= 1.0
    assert len(rows["bundled"]["by_family_alone"]) == 9  # problem i draws family i % 9
    chosen = load_maneuver_model(tmp_path / "chosen.pt")
    for (k, a), b in zip(bundled.state_dict().items(), chosen.state_dict().values()):
        assert torch.equal(a, b), k
    assert "optimizer" not in torch.load(tmp_path / "chosen.pt", weights_only=True)


def test_bad_arguments_are_refused(tmp_path):
    with pytest.raises(SystemExit):
        select.main([str(tmp_path / "missing.pt"), "--n", "5"])
    with pytest.raises(SystemExit):
        select.main(["bundled", "--n", "0"])
