"""The vehicle: dimensions, curvature limit, footprint rectangle and its cover by discs."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from ._array import array_module, like
from .errors import InputError, VehicleMismatchError, check_finite_scalar


@dataclass(frozen=True)
class Vehicle:
    """A car-like vehicle; lengths in metres, curvature in 1/m. Defaults: the paper's car (docs/design.md §3).

    The reference point is the centre of the rear axle. ``front_overhang`` is measured from the
    front axle to the front bumper, ``rear_overhang`` from the rear axle to the rear bumper.
    """

    wheelbase: float = 2.5
    front_overhang: float = 0.875
    rear_overhang: float = 0.67
    width: float = 1.72
    kappa_max: float = 0.227

    def __post_init__(self) -> None:
        for name in ("wheelbase", "front_overhang", "rear_overhang", "width", "kappa_max"):
            v = check_finite_scalar(getattr(self, name), f"Vehicle.{name}")
            if v < 0 or (v == 0 and name != "rear_overhang"):
                raise InputError(f"Vehicle.{name} must be positive, got {v}")
            object.__setattr__(self, name, v)

    @property
    def front(self) -> float:
        """Distance from the rear axle to the front bumper [m]."""
        return self.wheelbase + self.front_overhang

    @property
    def rear(self) -> float:
        """Distance from the rear axle to the rear bumper [m]."""
        return self.rear_overhang

    @property
    def length(self) -> float:
        """Bumper-to-bumper length [m]."""
        return self.front + self.rear

    @property
    def min_turning_radius(self) -> float:
        """Radius of the tightest turn of the reference point, ``1 / kappa_max`` [m]."""
        return 1.0 / self.kappa_max

    def body_corners(self) -> np.ndarray:
        """Corners in the body frame, (4, 2): front-left, front-right, rear-right, rear-left."""
        w = self.width / 2.0
        return np.array([[self.front, w], [self.front, -w], [-self.rear, -w], [-self.rear, w]])

    def corners(self, poses: Any) -> Any:
        """Footprint corners ``(..., 4, 2)`` for poses ``(..., >=3)`` (numpy or torch; differentiable)."""
        return place_body_points(self.body_corners(), poses)

    def characteristic_points(self, poses: Any) -> Any:
        """Rear-axle centre and the 4 corners, ``(..., 5, 2)``: the points the paper's collision loss pulls."""
        body = np.vstack([[0.0, 0.0], self.body_corners()])
        return place_body_points(body, poses)

    def disc_cover(self, n: int = 4) -> tuple[np.ndarray, float]:
        """``n`` equal discs along the body that together contain the footprint rectangle.

        Returns body-frame centres ``(n, 2)`` and the common radius [m]. More discs hug the
        rectangle more tightly (the radius exceeds half the width by less).
        """
        if not isinstance(n, (int, np.integer)) or n < 1:
            raise InputError(f"disc count must be a positive integer, got {n!r}")
        half_seg = self.length / (2 * n)
        xs = -self.rear + half_seg * (2 * np.arange(n) + 1)
        centres = np.stack([xs, np.zeros(n)], -1)
        return centres, math.hypot(half_seg, self.width / 2.0)

    def disc_centres(self, poses: Any, n: int = 4) -> Any:
        """World centres ``(..., n, 2)`` of the disc cover for poses ``(..., >=3)``."""
        centres, _ = self.disc_cover(n)
        return place_body_points(centres, poses)


def place_body_points(body: np.ndarray, poses: Any) -> Any:
    """Body-frame points ``(K, 2)`` placed at poses ``(..., >=3)`` -> ``(..., K, 2)`` (numpy or torch)."""
    if isinstance(poses, np.ndarray) and poses.ndim == 1 and poses.dtype == np.float64:
        # one pose (a planner's start and goal checks): the same float operations on Python floats
        px, py, th = float(poses[0]), float(poses[1]), float(poses[2])
        c, s = math.cos(th), math.sin(th)
        return np.array([[px + c * bx - s * by, py + s * bx + c * by] for bx, by in np.asarray(body, dtype=np.float64).tolist()])
    xp = array_module(poses)
    b = like(body, poses)
    c = xp.cos(poses[..., 2])[..., None]
    s = xp.sin(poses[..., 2])[..., None]
    x = poses[..., 0][..., None] + c * b[:, 0] - s * b[:, 1]
    y = poses[..., 1][..., None] + s * b[:, 0] + c * b[:, 1]
    return xp.stack([x, y], -1)


def same_vehicle(a: Vehicle, b: Vehicle) -> bool:
    """True when two vehicles have the same dimensions and kappa_max (to 1e-9 relative: a JSON round trip)."""
    return all(math.isclose(getattr(a, f.name), getattr(b, f.name), rel_tol=1e-9, abs_tol=1e-12) for f in fields(Vehicle))


def require_same_vehicle(expected: Vehicle, actual: Any, what: str) -> None:
    """Raise :class:`VehicleMismatchError` unless ``actual`` (the vehicle ``what`` was built or trained
    for) is ``expected``; the message names every differing dimension."""
    if not isinstance(actual, Vehicle):
        raise VehicleMismatchError(f"{what} declares no vehicle (got {type(actual).__name__})")
    if not same_vehicle(expected, actual):
        diff = ", ".join(f"{f.name} {getattr(actual, f.name):g} (planner: {getattr(expected, f.name):g})"
                         for f in fields(Vehicle) if not math.isclose(getattr(actual, f.name), getattr(expected, f.name),
                                                                       rel_tol=1e-9, abs_tol=1e-12))
        raise VehicleMismatchError(f"{what} was built for another vehicle: {diff}; build it for the planner's "
                                   "vehicle (a network: train or fine-tune one for it)")
