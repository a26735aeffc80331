"""Seeds for the refiner other than the network's: a least-squares fit to a reference path, perturbed.

A scenario's reference path is feasible; the tree spline that follows it best (boundary points from
the start, goal and start curvature as the tree builds them, inner points by linear least squares)
is a stand-in for a good network output, and :func:`perturb` makes it a worse one. Benchmarks use
them before a trained network exists.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from nnwarmstart.bspline import (BSplinePath, basis_at, boundary_points, clamped_knots, default_tangent_length,
                                 local_goal)
from nnwarmstart.errors import InputError, ShapeError, as_float_array, check_finite_scalar
from nnwarmstart.geometry import Pose, to_local


def fit_reference(start: Pose, goal: Pose, reference: Any, n_control: int = 12, degree: int = 7,
                  smooth: float = 0.05, corrections: int = 4) -> BSplinePath:
    """The spline with the tree's boundary points whose inner points best fit ``reference`` (R, >=2).

    ``reference`` holds positions (or poses) along a path from ``start`` to ``goal``, in the same
    frame as both. Each reference point is matched at the spline parameter where the spline has
    covered the same fraction of its length as the reference there (found by ``corrections`` rounds
    of fitting and re-parametrising; matching at the reference's own arc-length fraction instead
    puts a kink next to the short fixed end tangents). Returns the path in the caller's frame.
    ``smooth`` weighs the squared second differences of the control polygon against the mean
    squared fit error [m^2]: the degree-7 basis overlaps so much that an unweighted fit puts the
    control points on a zig-zag with curvature spikes.
    """
    g = local_goal(start, goal)
    ref = as_float_array(reference, "reference", shape=(None, None))
    if ref.shape[0] < 2 or ref.shape[1] < 2:
        raise ShapeError(f"reference must have shape (R >= 2, >= 2), got {ref.shape}")
    if n_control < degree + 1 or n_control < 6:
        raise InputError(f"need at least max(degree + 1, 6) control points, got {n_control}")
    smooth = check_finite_scalar(smooth, "smooth")
    if smooth < 0:
        raise InputError(f"smooth must be >= 0, got {smooth}")
    local = to_local(ref[:, :2], start)
    seg = np.hypot(*np.diff(local, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] <= 0:
        raise InputError("reference has zero length")
    frac = s / s[-1]
    knots = clamped_knots(n_control, degree)
    chord = float(np.hypot(g.x, g.y))
    a = default_tangent_length(chord, n_control)
    p0, p1, p2, pn2, pn1 = boundary_points(np.array([g.x, g.y, g.theta]), np.float64(start.kappa), a, a, knots, degree)
    fixed_idx = [0, 1, 2, n_control - 2, n_control - 1]
    free_idx = list(range(3, n_control - 2))
    fixed = np.stack([p0, p1, p2, pn2, pn1])
    d2 = np.diff(np.eye(n_control), 2, axis=0)
    reg_lhs = smooth * d2[:, free_idx].T @ d2[:, free_idx]
    reg_rhs = -smooth * d2[:, free_idx].T @ (d2[:, fixed_idx] @ fixed)
    dense_t = np.linspace(0.0, 1.0, 512)
    dense_b = basis_at(knots, degree, dense_t, 0)
    t = frac
    cp = np.empty((n_control, 2))
    cp[fixed_idx] = fixed
    for _ in range(int(corrections) + 1):
        b = basis_at(knots, degree, t, 0)
        a_free = b[:, free_idx]
        rhs = local - b[:, fixed_idx] @ fixed
        n_ref = len(t)
        cp[free_idx] = np.linalg.solve(a_free.T @ a_free / n_ref + reg_lhs, a_free.T @ rhs / n_ref + reg_rhs)
        xy = dense_b @ cp
        covered = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
        t = np.interp(frac, covered / covered[-1], dense_t)
    return BSplinePath(cp, degree).transformed(start)


def perturb(path: BSplinePath, sigma: float, rng: np.random.Generator) -> BSplinePath:
    """``path`` with Gaussian noise of ``sigma`` metres on every inner control point (the three at
    the start and the two at the goal stay, so the boundary conditions still hold)."""
    sigma = check_finite_scalar(sigma, "sigma")
    if sigma < 0:
        raise InputError(f"sigma must be >= 0, got {sigma}")
    if not isinstance(rng, np.random.Generator):
        raise InputError("rng must be a numpy Generator (np.random.default_rng(seed))")
    cp = np.array(path.control_points)
    cp[3:-2] += rng.normal(0.0, sigma, cp[3:-2].shape)
    return BSplinePath(cp, path.degree, path.knots)
