import numpy as np
import pytest
import torch
from hypothesis import given
from hypothesis import strategies as st

from nnwarmstart import InputError, Vehicle


def test_paper_car_defaults():
    v = Vehicle()
    assert v.length == pytest.approx(4.045)
    assert v.front == pytest.approx(3.375)
    assert v.rear == pytest.approx(0.67)
    assert v.min_turning_radius == pytest.approx(1 / 0.227)


def test_corners_at_origin_and_rotated():
    v = Vehicle()
    c = v.corners(np.array([0.0, 0.0, 0.0]))
    np.testing.assert_allclose(c, [[3.375, 0.86], [3.375, -0.86], [-0.67, -0.86], [-0.67, 0.86]])
    r = v.corners(np.array([1.0, 1.0, np.pi / 2]))
    np.testing.assert_allclose(r[0], [1.0 - 0.86, 1.0 + 3.375], atol=1e-12)


def test_corners_numpy_torch_agree_and_differentiable():
    v = Vehicle()
    poses = np.random.default_rng(1).normal(size=(4, 6, 3))
    t = torch.tensor(poses, requires_grad=True)
    out = v.characteristic_points(t)
    assert out.shape == (4, 6, 5, 2)
    np.testing.assert_allclose(out.detach().numpy(), v.characteristic_points(poses), atol=1e-12)
    out.sum().backward()
    assert torch.isfinite(t.grad).all()


@given(st.integers(1, 8), st.floats(0.0, 1.0), st.floats(0.0, 1.0))
def test_discs_contain_rectangle(n, fx, fy):
    v = Vehicle()
    centres, radius = v.disc_cover(n)
    point = np.array([-v.rear + fx * v.length, (fy - 0.5) * v.width])
    assert np.min(np.hypot(*(centres - point).T)) <= radius + 1e-12


def test_more_discs_hug_tighter():
    v = Vehicle()
    radii = [v.disc_cover(n)[1] for n in range(1, 7)]
    assert all(a > b for a, b in zip(radii, radii[1:]))
    assert radii[-1] > v.width / 2


def test_bad_vehicle_and_disc_count():
    with pytest.raises(InputError):
        Vehicle(width=-1.0)
    with pytest.raises(InputError):
        Vehicle(kappa_max=float("nan"))
    with pytest.raises(InputError):
        Vehicle().disc_cover(0)
