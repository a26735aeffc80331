import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from nnwarmstart import InputError, MapFileError, OccupancyGrid, Pose, ShapeError
from nnwarmstart.grid import bilinear


def brute_sdf(occ: np.ndarray, res: float) -> np.ndarray:
    """Exact signed distance from each cell centre to the obstacle region (outside = obstacle)."""
    h, w = occ.shape
    pad = np.pad(occ, 1, constant_values=True)
    ii, jj = np.nonzero(pad)
    fi, fj = np.nonzero(~pad)
    out = np.zeros((h, w))
    for i in range(h):
        for j in range(w):
            cy, cx = (i + 1.5) * res, (j + 1.5) * res
            if occ[i, j]:
                ci, cj = fi, fj
            else:
                ci, cj = ii, jj
            dx = np.maximum(np.maximum(cj * res - cx, cx - (cj + 1) * res), 0.0)
            dy = np.maximum(np.maximum(ci * res - cy, cy - (ci + 1) * res), 0.0)
            d = np.min(np.hypot(dx, dy)) if len(ci) else 10.0
            out[i, j] = -d if occ[i, j] else d
    return out


@settings(max_examples=40, deadline=None)
@given(arrays(bool, st.tuples(st.integers(2, 9), st.integers(2, 9)), elements=st.booleans()),
       st.sampled_from([0.1, 0.2, 0.5]))
def test_sdf_matches_brute_force_within_half_a_cell(occ, res):
    g = OccupancyGrid(occ, res)
    if not occ.all():
        assert np.max(np.abs(g.sdf - brute_sdf(occ, res))) <= res / 2 + 1e-9
    assert np.all((g.sdf > 0) == ~occ) or occ.all()


def test_sdf_signs_and_cache():
    g = OccupancyGrid.empty().with_box(5.0, 7.0, -1.0, 1.0)
    assert g.sdf is g.sdf
    assert g.sdf_at([[6.0, 0.0]])[0] < 0
    assert g.sdf_at([[3.0, 0.0]])[0] == pytest.approx(2.0, abs=1e-9)
    # outside the map the field keeps decreasing
    assert g.sdf_at([[-5.0, 0.0]])[0] < g.sdf_at([[-1.3, 0.0]])[0] < 0.2


def test_bilinear_numpy_torch_agree_and_gradient():
    rng = np.random.default_rng(3)
    g = OccupancyGrid(rng.random((40, 50)) > 0.8, 0.2, (-1.0, -4.0))
    pts = rng.uniform([-2, -5], [10, 5], size=(300, 2))
    a = g.sdf_at(pts)
    t = torch.tensor(pts, requires_grad=True)
    b = g.sdf_at(t)
    np.testing.assert_allclose(a, b.detach().numpy(), atol=1e-9)
    b.sum().backward()
    assert torch.isfinite(t.grad).all() and (t.grad.abs().sum() > 0)
    centres = g.cell_centres(*np.nonzero(np.ones(g.shape, bool)))
    np.testing.assert_allclose(g.sdf_at(centres), g.sdf.ravel(), atol=1e-9)


def test_bilinear_batched_matches_single():
    rng = np.random.default_rng(4)
    vals = rng.normal(size=(3, 8, 9))
    pts = rng.uniform(-0.5, 2.5, size=(3, 11, 2))
    batched = bilinear(torch.tensor(vals), torch.tensor(pts), 0.25, (0.0, 0.0)).numpy()
    for k in range(3):
        np.testing.assert_allclose(batched[k], bilinear(vals[k], pts[k], 0.25, (0.0, 0.0)), atol=1e-12)


def test_world_cell_conversion_follows_ros_convention():
    g = OccupancyGrid(np.zeros((4, 6), bool), 0.5, (10.0, 20.0))
    i, j = g.world_to_cell([[10.1, 20.1], [12.9, 21.6], [9.9, 20.0]])
    assert list(i) == [0, 3, 0] and list(j) == [0, 5, -1]
    np.testing.assert_allclose(g.cell_centres(3, 5), [12.75, 21.75])
    assert list(g.contains([[10.1, 20.1], [9.9, 20.0]])) == [True, False]
    assert g.extent == (10.0, 13.0, 20.0, 22.0)


def random_grid(seed: int, shape=(30, 40)) -> OccupancyGrid:
    rng = np.random.default_rng(seed)
    return OccupancyGrid(rng.random(shape) > 0.7, 0.2, (1.5, -2.5))


@pytest.mark.parametrize("suffix", [".png", ".pgm"])
def test_image_round_trip_keeps_every_cell(tmp_path, suffix):
    g = random_grid(0)
    path = g.to_image(tmp_path / f"map{suffix}")
    back = OccupancyGrid.load(path, resolution=0.2, origin=(1.5, -2.5))
    assert np.array_equal(back.occupied, g.occupied)


def test_image_rows_are_flipped(tmp_path):
    occ = np.zeros((5, 5), bool)
    occ[0, 0] = True  # lowest y, lowest x -> bottom-left pixel of the image
    path = OccupancyGrid(occ, 1.0).to_image(tmp_path / "m.png")
    from PIL import Image

    pix = np.asarray(Image.open(path))
    assert pix[4, 0] == 0 and pix[0, 0] == 254


def test_ros_yaml_round_trip(tmp_path):
    g = random_grid(1)
    (tmp_path / "sub").mkdir()
    path = g.to_ros_yaml(tmp_path / "sub" / "map.yaml")
    back = OccupancyGrid.load(path)
    assert np.array_equal(back.occupied, g.occupied)
    assert back.resolution == g.resolution and back.origin == g.origin


def test_npy_round_trip(tmp_path):
    g = random_grid(2)
    back = OccupancyGrid.load(g.to_npy(tmp_path / "m.npy"), resolution=0.2, origin=(1.5, -2.5))
    assert np.array_equal(back.occupied, g.occupied)


def test_unreadable_files_raise_map_file_error(tmp_path):
    with pytest.raises(MapFileError):
        OccupancyGrid.load(tmp_path / "missing.png")
    bad = tmp_path / "bad.png"
    bad.write_bytes(b"not an image")
    with pytest.raises(MapFileError):
        OccupancyGrid.load(bad)
    yml = tmp_path / "bad.yaml"
    yml.write_text("resolution: 0.1\n")
    with pytest.raises(MapFileError):
        OccupancyGrid.load(yml)
    yml.write_text("image: nothere.pgm\nresolution: 0.1\norigin: [0, 0, 0]\n")
    with pytest.raises(MapFileError):
        OccupancyGrid.load(yml)
    with pytest.raises(MapFileError):
        OccupancyGrid.load(tmp_path / "map.txt")
    np.save(tmp_path / "v.npy", np.zeros(5))
    with pytest.raises(MapFileError):
        OccupancyGrid.load(tmp_path / "v.npy")


def test_bad_grid_arguments():
    with pytest.raises(InputError):
        OccupancyGrid(np.zeros((4, 4), bool), 0.0)
    with pytest.raises(InputError):
        OccupancyGrid(np.zeros((4, 4), bool), -0.2)
    with pytest.raises(ShapeError):
        OccupancyGrid(np.zeros(16, bool), 0.2)
    with pytest.raises(InputError):
        OccupancyGrid(np.full((4, 4), np.nan), 0.2)
    with pytest.raises(InputError):
        OccupancyGrid([[0, 1], [1, 0]], 0.2)
    with pytest.raises(ShapeError):
        OccupancyGrid(np.zeros((4, 4), bool), 0.2, (0.0, 0.0, 0.0))


def test_local_places_obstacle_after_rotation():
    world = OccupancyGrid(np.zeros((500, 500), bool), 0.2, (-50.0, -50.0))
    start = Pose(10.0, -7.0, 0.7, 0.05)
    target_local = np.array([8.0, 3.0])
    c, s = math.cos(start.theta), math.sin(start.theta)
    wx = start.x + c * target_local[0] - s * target_local[1]
    wy = start.y + s * target_local[0] + c * target_local[1]
    world = world.with_box(wx - 0.3, wx + 0.3, wy - 0.3, wy + 0.3)
    loc = world.local(start)
    assert loc.shape == (128, 128)
    assert loc.origin == pytest.approx((-1.4, -12.8))
    assert loc.occupied_at([target_local])[0]
    occ_pts = loc.cell_centres(*np.nonzero(loc.occupied))
    assert np.max(np.hypot(*(occ_pts - target_local).T)) < 0.8
    assert not loc.occupied_at([[0.0, 0.0], [8.0, -3.0]]).any()


def test_local_of_aligned_start_is_a_crop():
    rng = np.random.default_rng(5)
    world = OccupancyGrid(rng.random((300, 300)) > 0.9, 0.2, (0.0, 0.0))
    start = Pose(20.0, 30.0, 0.0)
    loc = world.local(start)
    j0, i0 = int(round((20.0 - 1.4) / 0.2)), int(round((30.0 - 12.8) / 0.2))
    assert np.array_equal(loc.occupied, world.occupied[i0:i0 + 128, j0:j0 + 128])


def test_local_outside_source_is_occupied():
    world = OccupancyGrid(np.zeros((50, 50), bool), 0.2, (0.0, 0.0))
    loc = world.local(Pose(5.0, 5.0, 0.0))
    assert loc.occupied[0, 0] and not loc.occupied_at([[0.0, 0.0]])[0]
    free = world.local(Pose(5.0, 5.0, 0.0), outside_occupied=False)
    assert not free.occupied.any()


def test_rectangle_collides_is_exact_against_cells():
    g = OccupancyGrid.empty().with_box(5.0, 5.2, 0.0, 0.2)  # one cell [5, 5.2] x [0, 0.2]
    def rect(cx, cy, hw, hh, th=0.0):
        c, s = math.cos(th), math.sin(th)
        local = np.array([[hw, hh], [hw, -hh], [-hw, -hh], [-hw, hh]])
        return local @ np.array([[c, s], [-s, c]]) + [cx, cy]
    assert g.rectangle_collides(rect(5.1, 0.1, 0.05, 0.05))
    assert not g.rectangle_collides(rect(5.1, 0.35, 0.5, 0.1))  # 5 cm above the cell
    assert g.rectangle_collides(rect(5.1, 0.25, 0.5, 0.1))  # 5 cm into it
    # a 45-degree square (an edge faces the cell's corner) just missing it although the bounding boxes overlap
    reach = 0.3
    off = (reach + 0.02) / math.sqrt(2)
    assert not g.rectangle_collides(rect(5.2 + off, 0.2 + off, 0.3, 0.3, math.pi / 4))
    off = (reach - 0.02) / math.sqrt(2)
    assert g.rectangle_collides(rect(5.2 + off, 0.2 + off, 0.3, 0.3, math.pi / 4))
    assert g.rectangle_collides(rect(5.25, 0.25, 0.1, 0.1, math.pi / 4))
    assert g.rectangle_collides(rect(-1.3, 0.0, 0.5, 0.5))  # leaves the map


def test_cells_share_the_read_only_array_in_the_same_frame():
    rng = np.random.default_rng(2)
    g = OccupancyGrid(rng.random((30, 40)) < 0.3, 0.05, (1.0, -2.0))
    sub = g.cells(3, 17, 5, 29)
    assert sub.shape == (14, 24) and sub.resolution == g.resolution
    assert sub.origin == pytest.approx((1.0 + 5 * 0.05, -2.0 + 3 * 0.05))
    assert np.shares_memory(sub.occupied, g.occupied) and not sub.occupied.flags.writeable
    np.testing.assert_array_equal(sub.occupied, g.occupied[3:17, 5:29])
    pts = sub.cell_centres(*np.nonzero(np.ones(sub.shape, dtype=bool)))
    np.testing.assert_array_equal(sub.occupied_at(pts), g.occupied_at(pts))
    np.testing.assert_allclose(sub.sdf, OccupancyGrid(np.array(sub.occupied), 0.05, sub.origin).sdf)
    with pytest.raises(ValueError):
        sub.occupied[0, 0] = True
