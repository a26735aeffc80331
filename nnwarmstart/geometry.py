"""Poses and rigid-frame transforms (SI units, radians; reference point = rear-axle centre)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ._array import array_module
from .errors import InputError, ShapeError, as_float_array, check_finite_scalar


def wrap_angle(theta: Any) -> Any:
    """Wrap angles (numpy, torch or float) into [-pi, pi)."""
    if isinstance(theta, (float, int)):
        return (float(theta) + math.pi) % (2.0 * math.pi) - math.pi
    xp = array_module(theta)
    return xp.remainder(theta + math.pi, 2.0 * math.pi) - math.pi


@dataclass(frozen=True)
class Pose:
    """A planar pose: position ``x, y`` [m], heading ``theta`` [rad], path curvature ``kappa`` [1/m].

    ``kappa`` is the signed curvature of the path at this pose (positive = turning left); it is
    invariant under rigid transforms, so it is carried unchanged between frames.
    """

    x: float
    y: float
    theta: float
    kappa: float = 0.0

    def __post_init__(self) -> None:
        for name in ("x", "y", "theta", "kappa"):
            object.__setattr__(self, name, check_finite_scalar(getattr(self, name), f"Pose.{name}"))

    @classmethod
    def from_array(cls, values: Any) -> "Pose":
        """Pose from ``(x, y, theta)`` or ``(x, y, theta, kappa)``."""
        arr = as_float_array(values, "pose", shape=None)
        if arr.ndim != 1 or arr.size not in (3, 4):
            raise ShapeError(f"pose must be (x, y, theta) or (x, y, theta, kappa), got shape {arr.shape}")
        return cls(*(float(v) for v in arr))

    def as_array(self) -> np.ndarray:
        """``[x, y, theta, kappa]`` as float64."""
        return np.array([self.x, self.y, self.theta, self.kappa])

    @property
    def xy(self) -> np.ndarray:
        """Position as a (2,) array [m]."""
        return np.array([self.x, self.y])

    def relative_to(self, frame: "Pose") -> "Pose":
        """This pose expressed in the local frame of ``frame`` (``frame`` becomes the origin, heading +x)."""
        # to_local's float operations, in the same order, on Python floats (no array overhead for one pose)
        c, s = math.cos(frame.theta), math.sin(frame.theta)
        dx, dy = self.x - frame.x, self.y - frame.y
        return Pose(c * dx + s * dy, -s * dx + c * dy, wrap_angle(self.theta - frame.theta), self.kappa)

    def to_world(self, frame: "Pose") -> "Pose":
        """Inverse of :meth:`relative_to`: this pose, given in ``frame``'s local frame, in world coordinates."""
        x, y, th = to_world(np.array([[self.x, self.y, self.theta]]), frame)[0]
        return Pose(float(x), float(y), float(th), self.kappa)

    def distance_to(self, other: "Pose") -> float:
        """Euclidean distance between the two positions [m]."""
        return math.hypot(other.x - self.x, other.y - self.y)


def arc_curvature(turn: np.ndarray, chord: np.ndarray, zero_chord: float = 1e-9) -> tuple[np.ndarray, np.ndarray]:
    """Mean curvature ``|turn| / arc`` [1/m] and arc length [m] of segments taken as circular arcs that turn
    by ``turn`` [rad] over chords ``chord`` [m] (the exact checker's rule between two poses; a segment
    shorter than ``zero_chord`` that turns has infinite curvature)."""
    half = 0.5 * np.abs(turn)
    with np.errstate(divide="ignore", invalid="ignore"):
        arc = np.where(half > 1e-9, chord * half / np.sin(np.minimum(half, math.pi / 2)), chord)
        k = np.where(arc > zero_chord, np.abs(turn) / arc, np.where(np.abs(turn) > 1e-9, np.inf, 0.0))
    return k, arc


def as_pose(value: Any, name: str) -> Pose:
    """``value`` as a :class:`Pose`: a Pose as is, or ``(x, y, theta[, kappa])``; a typed error naming ``name`` otherwise."""
    if isinstance(value, Pose):
        return value
    if isinstance(value, (str, bytes, dict)) or value is None:
        raise InputError(f"{name} must be a Pose or (x, y, theta[, kappa]), got {type(value).__name__}")
    try:
        return Pose.from_array(value)
    except InputError as exc:
        raise type(exc)(f"{name}: {exc}") from exc


def to_local(points: Any, frame: Pose) -> Any:
    """Express world points ``(..., 2)`` or poses ``(..., 3)`` in ``frame``'s local frame."""
    xp = array_module(points)
    c, s = math.cos(frame.theta), math.sin(frame.theta)
    dx = points[..., 0] - frame.x
    dy = points[..., 1] - frame.y
    cols = [c * dx + s * dy, -s * dx + c * dy]
    if points.shape[-1] >= 3:
        cols.append(wrap_angle(points[..., 2] - frame.theta))
        cols.extend(points[..., k] for k in range(3, points.shape[-1]))
    return xp.stack(cols, -1)


def to_world(points: Any, frame: Pose) -> Any:
    """Inverse of :func:`to_local`: local points ``(..., 2)`` or poses ``(..., 3)`` of ``frame`` in world coordinates."""
    xp = array_module(points)
    c, s = math.cos(frame.theta), math.sin(frame.theta)
    lx, ly = points[..., 0], points[..., 1]
    cols = [frame.x + c * lx - s * ly, frame.y + s * lx + c * ly]
    if points.shape[-1] >= 3:
        cols.append(wrap_angle(points[..., 2] + frame.theta))
        cols.extend(points[..., k] for k in range(3, points.shape[-1]))
    return xp.stack(cols, -1)
