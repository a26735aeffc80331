"""ROS 2 adapters without rclpy: messages as plain namespaces, the unknown-cell policy, the
occupancy threshold, rotated map origins (conservative resampling checked against exact polygon
geometry) and Path messages; plus the same unknown policy for arrays and files."""

import math
import warnings
from types import SimpleNamespace as NS

import numpy as np
import pytest
from shapely.geometry import Polygon, box
from shapely.ops import unary_union

from nnwarmstart import InputError, OccupancyGrid, Planner, Pose, PoseError, Vehicle
from nnwarmstart.errors import MapFileError
from nnwarmstart.geometry import to_world
from nnwarmstart.grid import MapAssumptionWarning
from nnwarmstart.ros import (from_ros_pose, grid_frame, grid_from_ros, path_message, quaternion_from_yaw,
                             yaw_from_quaternion)


def ros_pose(x, y, yaw):
    return NS(position=NS(x=x, y=y, z=0.0), orientation=NS(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2)))


def ros_grid(cells, res, x=0.0, y=0.0, yaw=0.0):
    """A nav_msgs/OccupancyGrid-shaped namespace; ``cells`` (H, W) int in ROS row order."""
    cells = np.asarray(cells, dtype=np.int8)
    info = NS(resolution=res, width=cells.shape[1], height=cells.shape[0], origin=ros_pose(x, y, yaw))
    return NS(header=NS(frame_id="map"), info=info, data=[int(v) for v in cells.ravel()])


def test_quaternions_and_poses():
    for yaw in (-3.0, -0.4, 0.0, 1.2, 3.1):
        assert math.isclose(yaw_from_quaternion(quaternion_from_yaw(yaw)), yaw, abs_tol=1e-12)
    p = from_ros_pose(ros_pose(1.5, -2.0, 0.7), kappa=0.1)
    assert (p.x, p.y, p.kappa) == (1.5, -2.0, 0.1) and math.isclose(p.theta, 0.7)
    stamped = NS(header=NS(frame_id="map"), pose=ros_pose(3.0, 4.0, -1.0))
    assert math.isclose(from_ros_pose(stamped).theta, -1.0)
    unnormalised = NS(position=NS(x=0, y=0, z=0), orientation=NS(x=0, y=0, z=2 * math.sin(0.3), w=2 * math.cos(0.3)))
    assert math.isclose(from_ros_pose(unnormalised).theta, 0.6)
    with pytest.raises(PoseError):
        from_ros_pose(NS(position=NS(x=0, y=0, z=0), orientation=NS(x=0.3, y=0, z=0, w=0.95)))
    with pytest.raises(PoseError):
        from_ros_pose(NS(position=NS(x=0, y=0, z=0), orientation=NS(x=0, y=0, z=0, w=0)))
    with pytest.raises(InputError):
        from_ros_pose(NS(position=NS(x=0, y=0)))
    with pytest.raises(InputError):
        from_ros_pose(NS(position=NS(x=float("nan"), y=0, z=0), orientation=NS(x=0, y=0, z=0, w=1)))


def test_grid_cells_unknown_policy_and_threshold():
    cells = np.zeros((4, 6), int)
    cells[0, 5] = 100   # lowest y, highest x
    cells[3, 0] = -1    # unknown
    cells[2, 2] = 30    # low cost
    msg = ros_grid(cells, 0.5, x=-1.0, y=2.0)
    g = OccupancyGrid.from_ros(msg)
    assert g.shape == (4, 6) and g.resolution == 0.5 and g.origin == (-1.0, 2.0)
    assert g.occupied_at([[-1.0 + 5.25, 2.25]])[0] and g.occupied[3, 0] and not g.occupied[2, 2]
    assert g.occupied.sum() == 2
    free_unknown = OccupancyGrid.from_ros(msg, unknown_occupied=False)
    assert not free_unknown.occupied[3, 0] and free_unknown.occupied.sum() == 1
    assert OccupancyGrid.from_ros(msg, occupied_threshold=20).occupied[2, 2]
    as_bytes = NS(info=msg.info, data=np.asarray(cells, np.int8).tobytes())
    assert np.array_equal(grid_from_ros(as_bytes).occupied, g.occupied)


def test_malformed_grid_messages():
    msg = ros_grid(np.zeros((3, 3)), 0.1)
    with pytest.raises(MapFileError):
        grid_from_ros(NS(info=msg.info, data=[0] * 8))
    with pytest.raises(MapFileError):
        grid_from_ros(NS(info=msg.info, data=[0] * 8 + [101]))
    with pytest.raises(MapFileError):
        grid_from_ros(NS(info=msg.info, data=["a"] * 9))
    with pytest.raises(MapFileError):
        grid_from_ros(NS(info=msg.info, data=[0.5] * 9))
    assert grid_from_ros(NS(info=msg.info, data=[100.0] * 9)).occupied.all()
    with pytest.raises(InputError):
        grid_from_ros(NS(data=[0] * 9))
    with pytest.raises(InputError):
        grid_from_ros(msg, rotated="ignore")
    with pytest.raises(InputError):
        grid_from_ros(msg, occupied_threshold=100)


def _source_polygons(occ, res, frame):
    """Exact world polygons of the occupied source cells and of the whole source map."""
    def poly(j0, i0, j1, i1):
        pts = np.array([[j0, i0], [j1, i0], [j1, i1], [j0, i1]], float) * res
        return Polygon(to_world(pts, frame))
    cells = unary_union([poly(j, i, j + 1, i + 1) for i, j in zip(*np.nonzero(occ))])
    return cells, poly(0, 0, occ.shape[1], occ.shape[0])


@pytest.mark.parametrize("yaw, target", [(0.5236, None), (-2.2, None), (math.pi / 2, None), (0.9, 0.4), (0.2, 0.1)])
def test_rotated_origin_is_resampled_conservatively_and_exactly(yaw, target):
    rng = np.random.default_rng(int(abs(yaw) * 100))
    cells = np.where(rng.random((9, 13)) < 0.15, 100, 0)
    cells[rng.random(cells.shape) < 0.05] = -1
    msg = ros_grid(cells, 0.25, x=3.0, y=-1.0, yaw=yaw)
    frame = grid_frame(msg)
    if target is None:
        g = OccupancyGrid.from_ros(msg)
    else:
        g = OccupancyGrid.from_rotated(cells != 0, 0.25, frame, target_resolution=target)
    assert g.resolution == (target or 0.25)
    occupied_src, src_map = _source_polygons(cells != 0, 0.25, frame)
    for i in range(g.height):
        for j in range(g.width):
            x0, y0 = g.origin[0] + j * g.resolution, g.origin[1] + i * g.resolution
            cell = box(x0, y0, x0 + g.resolution, y0 + g.resolution)
            expected = cell.intersection(occupied_src).area > 1e-9 or cell.difference(src_map).area > 1e-9
            assert g.occupied[i, j] == expected, (i, j)
    if math.isclose(yaw, math.pi / 2):  # a quarter turn maps cells onto cells: nothing grows
        assert g.shape == (13, 9) and g.occupied.sum() == (cells != 0).sum()


def test_zero_yaw_copies_cells_and_grid_mode_keeps_them():
    cells = np.where(np.random.default_rng(1).random((5, 7)) < 0.3, 100, 0)
    g = OccupancyGrid.from_ros(ros_grid(cells, 0.1, x=2.0, y=3.0))
    assert np.array_equal(g.occupied, cells > 0)
    rot = ros_grid(cells, 0.1, x=2.0, y=3.0, yaw=0.8)
    exact = OccupancyGrid.from_ros(rot, rotated="grid")
    assert np.array_equal(exact.occupied, cells > 0) and exact.origin == (0.0, 0.0)
    frame = grid_frame(rot)
    assert (frame.x, frame.y) == (2.0, 3.0) and math.isclose(frame.theta, 0.8)
    p = from_ros_pose(ros_pose(2.0, 3.0, 0.8), frame=frame)  # the grid's corner is its frame's origin
    assert np.allclose([p.x, p.y, p.theta], 0.0, atol=1e-12)
    msg = path_message(np.array([[0.1, 0.2, 0.3]]), "map", 0.0, frame=frame)
    back = from_ros_pose(msg.poses[0].pose, frame=frame)
    assert np.allclose([back.x, back.y, back.theta], [0.1, 0.2, 0.3])


@pytest.mark.parametrize("res", [0.1, 0.05, 0.3])
def test_zero_yaw_resampling_copies_cells_on_both_paths(res):
    from nnwarmstart.raster import window_occupancy

    cells = np.random.default_rng(7).random((11, 17)) < 0.3
    for yaw in (0.0, 2 * math.pi):  # the shortcut, and a full turn that rounds to it
        g = OccupancyGrid.from_rotated(cells, res, Pose(2.0, -3.0, yaw))
        assert np.array_equal(g.occupied, cells) and g.origin == (2.0, -3.0) and g.resolution == res
    # the general resampler at zero yaw (what from_rotated calls otherwise): a (rows, cols) window onto
    # the source's own cells copies them, neighbours sharing only an edge stay free, nothing is off the map
    src = OccupancyGrid(cells, res, (0.0, 0.0))
    occ = window_occupancy(src, Pose(0.0, 0.0, 0.0), cells.shape, res, (0.0, 0.0), outside_occupied=True)
    assert occ.shape == cells.shape and np.array_equal(occ, cells)
    # and a shifted frame (the inverse of frame (2, -3, 0)) lands on the same cells
    occ = window_occupancy(src, Pose(-2.0, 3.0, 0.0), cells.shape, res, (2.0, -3.0), outside_occupied=True)
    assert np.array_equal(occ, cells)


def test_plan_on_a_rotated_costmap_is_feasible_on_its_own_cells():
    from eval.feasibility import check_feasible
    from optimizer import Refiner, RefinerConfig

    cells = np.zeros((200, 400), int)       # 20 m x 10 m at 0.05 m
    cells[120:200, 140:160] = 100           # a wall from the top, 1 m thick
    cells[40:60, 160:170] = 100             # a block 0.26 m into the straight line: the path must swerve
    cells[:40, 250:280] = -1                # an unseen patch
    msg = ros_grid(cells, 0.05, x=10.0, y=5.0, yaw=0.35)
    frame = grid_frame(msg)
    grid = OccupancyGrid.from_ros(msg)
    exact = OccupancyGrid.from_ros(msg, rotated="grid")
    assert exact.rectangle_collides(Vehicle().corners(np.array([6.0, 3.6, 0.0])))  # straight ahead is blocked
    start, goal = Pose(1.5, 3.6, 0.0).to_world(frame), Pose(15.0, 3.6, 0.0).to_world(frame)
    # a generous time limit: the solve ends on convergence, so the test does not depend on the machine's load
    planner = Planner(refiner=Refiner(config=RefinerConfig(time_limit=5.0)))
    result = planner.plan(grid, start, goal, check=True)
    assert result.status == "refined" and result.feasible
    inverse = Pose(0.0, 0.0, 0.0).relative_to(frame)
    verdict = check_feasible(result.path.transformed(inverse), exact, Vehicle(), start.relative_to(frame),
                             goal.relative_to(frame))
    assert verdict.ok, verdict.reasons
    ros_path = result.to_ros_path("map", 12.25)
    assert ros_path.header.frame_id == "map" and ros_path.header.stamp.sec == 12
    assert ros_path.header.stamp.nanosec == 250_000_000 and len(ros_path.poses) == len(result.poses)
    for pose, row in zip(ros_path.poses[::37], result.poses[::37]):
        assert pose.header.frame_id == "map"
        back = from_ros_pose(pose)
        assert np.allclose([back.x, back.y], row[:2]) and math.isclose(math.cos(back.theta - row[2]), 1.0)


def test_path_message_checks_its_input():
    with pytest.raises(InputError):
        path_message(np.zeros((3, 2)), "map")
    with pytest.raises(InputError):
        path_message(np.zeros((3, 3)), 5)
    with pytest.raises(InputError):
        path_message(np.zeros((3, 3)), "map", stamp="now")
    stamp = NS(sec=3, nanosec=7)
    assert path_message(np.zeros((2, 3)), "odom", stamp).header.stamp is stamp


def test_numeric_arrays_treat_negative_as_unknown_and_occupied(tmp_path):
    ros_like = np.array([[0, -1, 100], [0, 0, 0]], dtype=np.int8)
    assert OccupancyGrid(ros_like, 0.1).occupied.tolist() == [[False, True, True], [False, False, False]]
    assert OccupancyGrid.from_array(ros_like, 0.1, unknown_occupied=False).occupied.sum() == 1
    assert OccupancyGrid.from_array(ros_like.astype(float) / 100, 0.1, occupied_threshold=0.99).occupied.sum() == 2
    path = tmp_path / "m.npy"
    np.save(path, ros_like)
    with pytest.warns(MapAssumptionWarning, match="resolution 0.2 m and origin"):
        g = OccupancyGrid.load(path)
    assert g.occupied.sum() == 2 and g.resolution == 0.2
    with pytest.warns(MapAssumptionWarning, match="origin"):
        OccupancyGrid.load(path, resolution=0.1)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        g = OccupancyGrid.load(path, resolution=0.1, origin=(0.0, 0.0), unknown_occupied=False)
    assert g.occupied.sum() == 1


def test_ros_yaml_with_yaw_is_resampled_not_refused(tmp_path):
    g = OccupancyGrid.empty((20, 30), 0.1, (0.0, 0.0)).with_box(1.0, 1.5, 0.5, 1.0)
    path = g.to_ros_yaml(tmp_path / "map.yaml")
    text = path.read_text().replace("- 0.0\n- 0.0\n- 0.0", "- 0.0\n- 0.0\n- 0.4")
    path.write_text(text)
    rotated = OccupancyGrid.load(path)
    frame = Pose(0.0, 0.0, 0.4)
    centre = to_world(np.array([[1.25, 0.75]]), frame)
    assert rotated.occupied_at(centre)[0]
    assert not rotated.occupied_at(to_world(np.array([[2.5, 1.5]]), frame))[0]
