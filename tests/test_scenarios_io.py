"""Scenario files: the paper's dataset format, hand-written JSON scenarios, and the CLI commands."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from PIL import Image

from nnwarmstart.cli import main
from nnwarmstart.errors import GoalError, InputError, MapFileError
from nnwarmstart.geometry import Pose
from nnwarmstart.grid import OccupancyGrid
from nnwarmstart.scenarios import generate, load, read_paper_dataset, read_paper_file, save
from nnwarmstart.scenarios.paper import read_paper_map


def _paper_image(path, blocks) -> None:
    """A 128x128 paper-format map: white free, black obstacles at pixel (row, column) ranges."""
    pix = np.full((128, 128), 255, dtype=np.uint8)
    for r0, r1, c0, c1 in blocks:
        pix[r0:r1, c0:c1] = 0
    Image.fromarray(pix, mode="L").save(path)


def _task(poses) -> str:
    return " ".join(["0.0"] + [f"{v:.6f}" for p in poses for v in p])


def test_paper_map_convention_with_an_asymmetric_obstacle(tmp_path) -> None:
    # rows 60..64 -> x = (120 - r) * 0.2 in [11.2, 12.0]; columns 20..29 -> y = (64 - c) * 0.2 in [7.0, 8.8]
    _paper_image(tmp_path / "m.png", [(60, 65, 20, 30)])
    grid = read_paper_map(tmp_path / "m.png")
    assert grid.occupied_at(np.array([[11.6, 7.9], [11.2, 7.0], [12.0, 8.8]])).all()
    assert not grid.occupied_at(np.array([[11.6, -7.9], [-11.6, 7.9], [7.9, 11.6], [0.0, 0.0]]), outside=False).any()
    assert grid.occupied_at(np.array([[12.2, 7.9], [11.6, 9.0]]), outside=False).sum() == 0
    assert int(np.asarray(grid.occupied).sum()) == 50


def test_paper_tasks_become_scenarios(tmp_path) -> None:
    _paper_image(tmp_path / "a.png", [(60, 65, 20, 30)])
    b = math.atan(0.1 * 2.5)
    lines = [
        _task([(0, 0, 0, b), (5, 0.5, 0.2, 0.0), (10, 2, 0.3, 0.0)]),  # kept
        _task([(0, 0, 0, 0), (2, 0, 0, 0), (4, 0.5, 0.1, 0.0)]),       # too close (<= 5 m)
        _task([(0, 0, 0, 0), (-3, 4, 2.0, 0), (-6, 1, 3.0, 0.0)]),     # behind the start
    ]
    (tmp_path / "a.path").write_text("\n".join(lines) + "\n")
    got = read_paper_file(tmp_path / "a.png")
    assert len(got) == 1
    s = got[0]
    assert s.category == "paper" and s.start.kappa == pytest.approx(0.1, abs=1e-5)
    assert (s.goal.x, s.goal.y, s.goal.theta) == pytest.approx((10.0, 2.0, 0.3))
    assert s.reference.shape == (64, 4) and np.allclose(s.reference[-1, :3], [10, 2, 0.3])
    assert s.grid.shape == (128, 128) and s.grid.origin == pytest.approx((-1.4, -12.8))
    # the obstacle is on the left ahead, never on the right; resampling may only grow it
    assert s.grid.occupied_at(np.array([[11.6, 7.9]])).all()
    assert not s.grid.occupied_at(np.array([[11.6, -7.9]])).any()
    assert int(np.asarray(s.grid.occupied).sum()) >= 50


def test_paper_tasks_with_a_moved_start_are_put_in_its_frame(tmp_path) -> None:
    _paper_image(tmp_path / "b.png", [(60, 65, 20, 30)])
    (tmp_path / "b.path").write_text(_task([(1.0, 0.0, 0.0, 0.0), (6, 0, 0, 0), (12.0, 0.0, 0.0, 0.0)]) + "\n")
    (s,) = read_paper_file(tmp_path / "b.png")
    assert s.goal.x == pytest.approx(11.0)
    assert s.grid.occupied_at(np.array([[10.6, 7.9]])).all()


def test_paper_dataset_folder_layout_and_errors(tmp_path) -> None:
    folder = tmp_path / "data" / "test" / "all"
    folder.mkdir(parents=True)
    for name in ("m1", "m2"):
        _paper_image(folder / f"{name}.png", [(10, 20, 100, 110)])
        (folder / f"{name}.path").write_text(_task([(0, 0, 0, 0), (8, 1, 0.2, 0.0)]) + "\n")
    assert len(read_paper_dataset(tmp_path, "test")) == 2
    assert len(read_paper_dataset(tmp_path, "test", limit=1)) == 1
    with pytest.raises(MapFileError):
        read_paper_dataset(tmp_path, "train")
    (folder / "m1.path").write_text("0 1 2\n")
    with pytest.raises(MapFileError):
        read_paper_dataset(tmp_path, "test")


def test_json_round_trip(tmp_path) -> None:
    s = generate(1, 9)[0]
    path = save(s, tmp_path / "one.json")
    assert (tmp_path / "one.png").exists()
    back = load(path)
    assert back == s


def test_json_scenario_in_a_world_frame_map(tmp_path) -> None:
    world = OccupancyGrid(np.zeros((200, 200), bool), 0.1, (0.0, 0.0)).with_box(14.0, 15.0, 9.0, 11.0)
    world.to_npy(tmp_path / "w.npy")
    spec = {"map": "w.npy", "resolution": 0.1, "origin": [0.0, 0.0],
            "start": {"x": 4.0, "y": 10.0, "theta": 0.0, "kappa": 0.02}, "goal": [12.0, 12.0, 0.5]}
    (tmp_path / "s.json").write_text(json.dumps(spec))
    s = load(tmp_path / "s.json")
    assert s.start == Pose(0.0, 0.0, 0.0, 0.02) and s.reference is None and s.category == "custom"
    assert (s.goal.x, s.goal.y) == pytest.approx((8.0, 2.0))
    assert s.grid.occupied_at(np.array([[10.5, 0.0]])).all()
    assert not s.grid.occupied_at(np.array([[10.5, 3.0], [5.0, 0.0]])).any()
    spec["start"] = [10.0, 10.0, math.pi / 2]
    spec["goal"] = [10.0, 16.0, math.pi / 2]
    (tmp_path / "r.json").write_text(json.dumps(spec))
    r = load(tmp_path / "r.json")
    assert (r.goal.x, r.goal.y, r.goal.theta) == pytest.approx((6.0, 0.0, 0.0), abs=1e-9)
    # the box at x 14..15, y 9..11 lies to the right of a car at (10, 10) heading +y
    assert r.grid.occupied_at(np.array([[0.0, -4.5]])).all()


def test_json_with_ros_yaml_map(tmp_path) -> None:
    OccupancyGrid.empty().with_box(8, 9, -1, 1).to_ros_yaml(tmp_path / "map.yaml")
    (tmp_path / "y.json").write_text(json.dumps({"map": "map.yaml", "start": [0, 0, 0], "goal": [6, 0, 0]}))
    s = load(tmp_path / "y.json")
    assert s.grid.occupied_at(np.array([[8.5, 0.0]])).all()
    (tmp_path / "bad.json").write_text(json.dumps({"map": "map.yaml", "resolution": 0.2, "start": [0, 0, 0],
                                                   "goal": [6, 0, 0]}))
    with pytest.raises(MapFileError):
        load(tmp_path / "bad.json")


@pytest.mark.parametrize("content, error", [
    (None, MapFileError),
    ("{not json", MapFileError),
    ('["a list"]', MapFileError),
    ('{"map": "m.png", "start": [0, 0, 0]}', MapFileError),
    ('{"map": "m.png", "start": [0, 0, 0], "goal": [6, 0, 0], "speed": 3}', MapFileError),
    ('{"map": "missing.png", "start": [0, 0, 0], "goal": [6, 0, 0]}', MapFileError),
    ('{"map": "m.png", "start": [0, 0], "goal": [6, 0, 0]}', MapFileError),
    ('{"map": "m.png", "start": {"x": 0, "y": 0}, "goal": [6, 0, 0]}', MapFileError),
    ('{"map": "m.png", "start": [0, 0, "north"], "goal": [6, 0, 0]}', InputError),
    ('{"map": "m.png", "start": [0, 0, 0], "goal": [-6, 0, 0]}', GoalError),
    ('{"map": "m.png", "start": [0, 0, 0], "goal": [6, 0, 0], "reference": [[0, 0]]}', MapFileError),
    ('{"map": "m.png", "start": [0, 0, 0], "goal": [6, 0, 0], "category": 7}', MapFileError),
    ('{"map": "m.png", "start": [0, 0, 0], "goal": [6, 0, 0], "category": " "}', MapFileError),
])
def test_json_bad_files(tmp_path, content, error) -> None:
    OccupancyGrid.empty().to_image(tmp_path / "m.png")
    path = tmp_path / "s.json"
    if content is not None:
        path.write_text(content)
    with pytest.raises(error):
        load(path)


def test_cli_generate_and_show(tmp_path, capsys) -> None:
    out = tmp_path / "ds"
    assert main(["generate", "--n", "8", "--seed", "2", "--out", str(out), "--shard-size", "4", "--quiet"]) == 0
    assert sorted(p.name for p in out.glob("*")) == ["manifest.json", "shard-00000.npz", "shard-00001.npz"]
    assert main(["generate", "--split", "test", "--n", "5", "--out", str(tmp_path / "x")]) == 2
    assert main(["generate", "--out", str(tmp_path / "x")]) == 2
    # merged: a range per source and noise drawn into every window
    assert main(["generate", "--merge", str(out), str(out), "--ranges", "all", "2:5", "--noise-seed", "3",
                 "--out", str(tmp_path / "m")]) == 0
    meta = json.loads((tmp_path / "m" / "manifest.json").read_text())
    assert meta["n"] == 11 and meta["noise_seed"] == 3 and meta["merged_from"][1]["range"] == [2, 5]
    assert main(["generate", "--merge", str(out), "--ranges", "2-5", "--out", str(tmp_path / "e1")]) == 2
    assert main(["generate", "--merge", str(out), "--ranges", "all", "all", "--out", str(tmp_path / "e2")]) == 2
    assert main(["generate", "--n", "3", "--seed", "1", "--noise-seed", "3", "--out", str(tmp_path / "e3")]) == 2
    assert main(["show-scenarios", "--out", str(tmp_path), "--per-category", "1", "--dpi", "40"]) == 0
    img = Image.open(tmp_path / "scenarios.png")
    assert img.size[0] > 50 and img.size[1] > 200
    assert "scenarios.png" in capsys.readouterr().out


def test_json_category_is_free_form(tmp_path) -> None:
    OccupancyGrid.empty().to_image(tmp_path / "m.png")
    (tmp_path / "s.json").write_text(json.dumps({"map": "m.png", "start": [0, 0, 0], "goal": [6, 0, 0],
                                                 "category": "Loading dock B"}))
    s = load(tmp_path / "s.json")
    assert s.category == "Loading dock B"
    with pytest.raises(InputError):
        s.category_index  # only the named categories have an index (dataset shards)


def test_json_in_its_own_frame(tmp_path) -> None:
    world = OccupancyGrid(np.zeros((200, 200), bool), 0.05, (-3.0, 2.0)).with_box(4.0, 4.5, 6.0, 7.0)
    world.to_npy(tmp_path / "w.npy")
    spec = {"map": "w.npy", "resolution": 0.05, "origin": [-3.0, 2.0], "start": [0.0, 5.0, 0.3, 0.01],
            "goal": [5.5, 9.0, 0.8]}
    (tmp_path / "s.json").write_text(json.dumps(spec))
    s = load(tmp_path / "s.json", window=False)
    assert np.array_equal(s.grid.occupied, world.occupied) and s.grid.resolution == 0.05
    assert s.grid.origin == (-3.0, 2.0) and s.start == Pose(0.0, 5.0, 0.3, 0.01) and s.goal == Pose(5.5, 9.0, 0.8)
    spec["goal"] = [-4.0, 5.0, 0.0]
    (tmp_path / "b.json").write_text(json.dumps(spec))
    with pytest.raises(GoalError):
        load(tmp_path / "b.json", window=False)
