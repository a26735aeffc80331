"""The version has one source; names stay importable from where users import them; PlanResult is built
by keyword."""

from __future__ import annotations

import dataclasses
import importlib
import re
import subprocess
import sys
from pathlib import Path

import pytest

import nnwarmstart
from nnwarmstart.cli import main

ROOT = Path(__file__).parents[1]


def test_version_single_source():
    from setuptools.config.pyprojecttoml import read_configuration

    text = (ROOT / "pyproject.toml").read_text()
    assert re.search(r'^dynamic = \["version"\]', text, flags=re.M)
    assert 'version = { attr = "nnwarmstart._version.__version__" }' in text
    assert not re.search(r'^version = "', text, flags=re.M)  # no second copy in [project]
    assert read_configuration(ROOT / "pyproject.toml")["project"]["version"] == nnwarmstart.__version__  # as pip sees it
    assert re.fullmatch(r"\d+\.\d+\.\d+", nnwarmstart.__version__)


def test_changelog_has_the_current_version():
    text = (ROOT / "CHANGELOG.md").read_text()
    assert f"## [{nnwarmstart.__version__}]" in text


def test_nnws_version(capsys):
    with pytest.raises(SystemExit) as stop:
        main(["--version"])
    assert stop.value.code == 0
    assert capsys.readouterr().out.strip() == f"nnws {nnwarmstart.__version__}"


def test_python_m_version_in_a_fresh_process():
    out = subprocess.run([sys.executable, "-m", "nnwarmstart", "--version"], capture_output=True, text=True,
                         cwd=ROOT, timeout=120)
    assert out.returncode == 0 and out.stdout.strip() == f"nnws {nnwarmstart.__version__}"


def test_checkpoint_records_the_version():
    from nnwarmstart.checkpoint import software_versions

    assert software_versions()["nnwarmstart"] == nnwarmstart.__version__


@pytest.mark.parametrize("module, names", [
    ("nnwarmstart.checkpoint", ["FORMAT", "FORMAT_VERSION", "Vehicle", "load_checkpoint", "load_model",
                                "model_from_checkpoint", "require_same_vehicle", "same_vehicle", "save_checkpoint",
                                "software_versions", "vehicle_from_dict"]),
    ("nnwarmstart.ros", ["ROTATED", "PLANAR_TOLERANCE", "Time", "Header", "Point", "Quaternion", "PoseMsg",
                         "PoseStamped", "PathMsg", "yaw_from_quaternion", "quaternion_from_yaw", "from_ros_pose",
                         "grid_frame", "grid_from_ros", "path_message", "to_ros_path", "OccupancyGrid"]),
    ("nnwarmstart.grid", ["LOCAL_SIZE", "LOCAL_RESOLUTION", "LOCAL_REAR", "LOCAL_ORIGIN", "LOCAL_EXTENT",
                          "OccupancyGrid", "MapAssumptionWarning", "region_sdf", "require_local_window"]),
    ("nnwarmstart.raster", ["window_occupancy", "window_bounds", "crop_grid", "window_crop"]),
    ("nnwarmstart.training", ["DataConfig", "OptimConfig", "TrainConfig", "PackedScenarios", "load_split",
                              "SDF_STEP", "Evaluation", "evaluate_model", "sdf_judge", "INIT_SCORE_LEAD",
                              "init_from_checkpoint", "HISTORY_FIELDS", "write_history", "TrainResult", "train"]),
])
def test_public_names_stay_importable(module, names):
    mod = importlib.import_module(module)
    missing = [n for n in names if not hasattr(mod, n)]
    assert not missing


def test_moved_names_are_the_same_objects():
    from nnwarmstart import checkpoint, grid, network, ros, ros_pose

    assert checkpoint.load_model is network.load_model
    assert ros.grid_from_ros is grid.grid_from_ros and ros.from_ros_pose is ros_pose.from_ros_pose
    assert grid.OccupancyGrid.from_ros.__func__ is not None


def test_plan_result_is_keyword_only():
    from nnwarmstart.planner import PlanResult

    fields = dataclasses.fields(PlanResult)
    assert len(fields) >= 19 and all(f.kw_only for f in fields)
    with pytest.raises(TypeError):
        PlanResult(None, None, None, "failed", None, 0, False, (), 0.0, 0.0, 0.0)  # positional: refused
