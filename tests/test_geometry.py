import math

import numpy as np
import pytest
import torch
from hypothesis import given
from hypothesis import strategies as st

from nnwarmstart import InputError, NonFiniteError, Pose, ShapeError, to_local, to_world, wrap_angle

coord = st.floats(-50, 50, allow_nan=False)
angle = st.floats(-math.pi, math.pi, allow_nan=False)


@given(coord, coord, angle, coord, coord, angle)
def test_relative_and_back_is_identity(x, y, th, fx, fy, fth):
    p, frame = Pose(x, y, th, 0.1), Pose(fx, fy, fth)
    back = p.relative_to(frame).to_world(frame)
    assert back.x == pytest.approx(x, abs=1e-9)
    assert back.y == pytest.approx(y, abs=1e-9)
    assert abs(wrap_angle(back.theta - th)) < 1e-9
    assert back.kappa == 0.1


def test_relative_to_known_values():
    frame = Pose(1.0, 2.0, math.pi / 2)
    p = Pose(1.0, 5.0, math.pi / 2).relative_to(frame)
    assert (p.x, p.y, p.theta) == pytest.approx((3.0, 0.0, 0.0), abs=1e-12)
    q = Pose(0.0, 2.0, 0.0).relative_to(frame)
    assert (q.x, q.y) == pytest.approx((0.0, 1.0), abs=1e-12)
    assert q.theta == pytest.approx(-math.pi / 2)


def test_batched_numpy_and_torch_agree():
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(7, 5, 3))
    frame = Pose(0.3, -1.2, 2.0)
    a = to_local(pts, frame)
    b = to_local(torch.tensor(pts), frame).numpy()
    np.testing.assert_allclose(a, b, atol=1e-12)
    np.testing.assert_allclose(to_world(a, frame)[..., :2], pts[..., :2], atol=1e-12)


def test_wrap_angle_range():
    vals = np.linspace(-20, 20, 1001)
    w = wrap_angle(vals)
    assert np.all(w >= -math.pi) and np.all(w < math.pi)
    np.testing.assert_allclose(np.cos(w), np.cos(vals), atol=1e-12)


def test_bad_poses_raise_typed_errors():
    with pytest.raises(NonFiniteError):
        Pose(float("nan"), 0.0, 0.0)
    with pytest.raises(NonFiniteError):
        Pose(0.0, 0.0, float("inf"))
    with pytest.raises(InputError):
        Pose("a", 0.0, 0.0)
    with pytest.raises(ShapeError):
        Pose.from_array([1.0, 2.0])
    assert Pose.from_array([1, 2, 3, 0.1]) == Pose(1.0, 2.0, 3.0, 0.1)
