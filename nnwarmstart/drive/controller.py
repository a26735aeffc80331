"""Tracking a plan on a kinematic bicycle: the model, a speed profile from the curvature, a path tracker.

The bicycle (reference point: the centre of the rear axle, as for every pose of the project)
    ``x' = v cos(theta)``, ``y' = v sin(theta)``, ``theta' = v tan(steer) / wheelbase``; the steering
    angle is limited to ``max_steer`` and moves at most ``steer_rate`` [rad/s]; the speed follows the
    command within ``accel`` / ``decel`` [m/s^2]. :func:`step` integrates one control period exactly for
    a constant steering angle (an arc), so the simulated car is not shortcut by the integrator.
The speed profile (:func:`speed_profile`)
    At every point of the path the speed is the least of ``v_max``, ``sqrt(a_lat / |kappa|)`` (lateral
    acceleration) and ``steer_rate`` over the steering rate the curvature's change would need there; a
    backward pass keeps decelerations within ``decel`` and stops the car at the path's end, a forward pass
    keeps accelerations within ``accel`` from the current speed.
The tracker (:class:`Tracker`)
    Curvature feedforward with a short preview (the steering rate limit makes the wheel lag), plus
    feedback on the lateral and heading errors of the rear axle against the nearest point of the path
    (the kinematic error dynamics of the rear-axle model: stable for these gains at any speed). Pure
    pursuit cuts corners by design, which a path planned within centimetres of parked cars cannot afford.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..footprint import Vehicle
from ..geometry import wrap_angle


@dataclass(frozen=True)
class CarLimits:
    """The simulated car's actuation: ``max_steer`` [rad] (default: the steering of ``kappa_max`` plus 15 %
    room for feedback), ``steer_rate`` [rad/s], ``v_max`` [m/s], ``accel`` / ``decel`` [m/s^2] and
    ``a_lat`` [m/s^2] the lateral acceleration the speed profile allows."""

    max_steer: float | None = None
    steer_rate: float = 0.7
    v_max: float = 6.0
    accel: float = 1.5
    decel: float = 2.5
    a_lat: float = 1.6

    def steer_limit(self, vehicle: Vehicle) -> float:
        """``max_steer``, or the default for ``vehicle``."""
        if self.max_steer is not None:
            return float(self.max_steer)
        return math.atan(vehicle.wheelbase * vehicle.kappa_max * 1.15)


@dataclass(frozen=True)
class CarState:
    """The simulated car: pose ``x, y`` [m], ``theta`` [rad] of the rear-axle centre, speed ``v`` [m/s],
    steering angle ``steer`` [rad]."""

    x: float
    y: float
    theta: float
    v: float = 0.0
    steer: float = 0.0


def step(state: CarState, v_cmd: float, steer_cmd: float, dt: float, vehicle: Vehicle, limits: CarLimits) -> CarState:
    """One control period ``dt`` [s] of the bicycle under the commands (limits applied)."""
    lim = limits.steer_limit(vehicle)
    target = min(max(steer_cmd, -lim), lim)
    ds_max = limits.steer_rate * dt
    steer = state.steer + min(max(target - state.steer, -ds_max), ds_max)
    dv = v_cmd - state.v
    v = state.v + min(max(dv, -limits.decel * dt), limits.accel * dt)
    v = max(v, 0.0)
    dist = 0.5 * (state.v + v) * dt
    # the arc of the mean steering angle over the period
    k = math.tan(0.5 * (state.steer + steer)) / vehicle.wheelbase
    turn = k * dist
    if abs(turn) < 1e-9:
        dx, dy = dist * math.cos(state.theta), dist * math.sin(state.theta)
    else:
        dx = (math.sin(state.theta + turn) - math.sin(state.theta)) / k
        dy = (math.cos(state.theta) - math.cos(state.theta + turn)) / k
    return CarState(state.x + dx, state.y + dy, float(wrap_angle(state.theta + turn)), v, steer)


def speed_profile(s: np.ndarray, kappa: np.ndarray, v0: float, vehicle: Vehicle, limits: CarLimits,
                  stop_at_end: bool = True) -> np.ndarray:
    """Speeds (N,) [m/s] along a path at arc lengths ``s`` (N,) with curvatures ``kappa`` (N,), starting at
    ``v0`` (see the module docstring)."""
    k = np.abs(kappa)
    v = np.minimum(limits.v_max, np.sqrt(limits.a_lat / np.maximum(k, 1e-6)))
    ds = np.maximum(np.diff(s), 1e-9)
    dk = np.abs(np.diff(kappa)) / ds
    dk = np.maximum(np.concatenate([dk, dk[-1:]]), np.concatenate([dk[:1], dk]))
    # steer rate = d(atan(L k))/dt = L k' v / (1 + (L k)^2); 0.7 of the limit, the rest is the feedback's
    lk = vehicle.wheelbase * k
    rate_cap = 0.7 * limits.steer_rate * (1.0 + lk ** 2) / np.maximum(vehicle.wheelbase * dk, 1e-9)
    v = np.minimum(v, rate_cap)
    if stop_at_end:
        v[-1] = 0.0
    for i in range(len(v) - 2, -1, -1):
        v[i] = min(v[i], math.sqrt(v[i + 1] ** 2 + 2.0 * limits.decel * ds[i]))
    v[0] = min(v[0], max(v0, 0.0))
    for i in range(1, len(v)):
        v[i] = min(v[i], math.sqrt(v[i - 1] ** 2 + 2.0 * limits.accel * ds[i - 1]))
    return v


@dataclass(frozen=True, eq=False)
class TrackedPath:
    """A path to follow in the map's frame: ``poses`` (N, 4) x, y, theta, kappa at arc lengths ``s`` (N,)
    [m], at most about 0.1 m apart."""

    poses: np.ndarray
    s: np.ndarray

    @classmethod
    def from_poses(cls, poses: np.ndarray, spacing: float = 0.1) -> "TrackedPath":
        """Resample poses (M, 4) by arc length at ``spacing`` [m] (linear in x, y, kappa; headings unwrapped)."""
        p = np.asarray(poses, dtype=float)
        seg = np.hypot(*np.diff(p[:, :2], axis=0).T)
        keep = np.concatenate([[True], seg > 1e-9])
        p = p[keep]
        s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(p[:, :2], axis=0).T))])
        n = max(2, int(math.ceil(s[-1] / spacing)) + 1)
        t = np.linspace(0.0, s[-1], n)
        th = np.unwrap(p[:, 2])
        out = np.stack([np.interp(t, s, p[:, 0]), np.interp(t, s, p[:, 1]), wrap_angle(np.interp(t, s, th)),
                        np.interp(t, s, p[:, 3])], axis=1)
        out[-1] = p[-1]
        return cls(out, t)

    @property
    def length(self) -> float:
        """Length [m]."""
        return float(self.s[-1])

    def project(self, x: float, y: float, near: float | None = None, window: float = 6.0) -> tuple[float, float, float]:
        """(arc length [m], signed lateral error [m], heading of the path [rad]) of the path point nearest
        ``(x, y)`` (searched within ``window`` [m] of ``near`` when given)."""
        lo, hi = 0, len(self.s) - 1
        if near is not None:
            lo = int(np.searchsorted(self.s, near - window))
            hi = min(int(np.searchsorted(self.s, near + window)), len(self.s) - 1)
            lo = min(lo, hi - 1) if hi > 0 else 0
        a = self.poses[lo:hi, :2]
        b = self.poses[lo + 1:hi + 1, :2]
        d = b - a
        t = np.clip(((x - a[:, 0]) * d[:, 0] + (y - a[:, 1]) * d[:, 1]) / np.maximum((d * d).sum(1), 1e-12), 0.0, 1.0)
        q = a + t[:, None] * d
        dist = np.hypot(q[:, 0] - x, q[:, 1] - y)
        k = int(np.argmin(dist))
        s = float(self.s[lo + k] + t[k] * (self.s[lo + k + 1] - self.s[lo + k]))
        h = float(math.atan2(d[k, 1], d[k, 0]))
        lat = -(x - q[k, 0]) * math.sin(h) + (y - q[k, 1]) * math.cos(h)
        return s, float(lat), h

    def at(self, s: float) -> np.ndarray:
        """The pose (4,) x, y, theta, kappa at arc length ``s`` [m] (clipped)."""
        s = min(max(float(s), 0.0), self.length)
        k = int(np.clip(np.searchsorted(self.s, s, side="right") - 1, 0, len(self.s) - 2))
        t = (s - self.s[k]) / max(self.s[k + 1] - self.s[k], 1e-12)
        a, b = self.poses[k], self.poses[k + 1]
        out = a + t * (b - a)
        out[2] = wrap_angle(a[2] + t * wrap_angle(b[2] - a[2]))
        return out

    def after(self, s: float) -> np.ndarray:
        """Poses (K, 4) from arc length ``s`` [m] on: the pose there, then the samples beyond it."""
        k = int(np.searchsorted(self.s, s, side="right"))
        return np.concatenate([self.at(s)[None], self.poses[k:]])

    def truncated(self, s: float) -> "TrackedPath":
        """This path up to arc length ``s`` [m]."""
        k = max(int(np.searchsorted(self.s, s, side="right")), 2)
        return TrackedPath(self.poses[:k], self.s[:k])

    def joined(self, s: float, other: "TrackedPath") -> "TrackedPath":
        """This path up to arc length ``s`` [m], then ``other`` (which starts where this one is at ``s``)."""
        k = int(np.searchsorted(self.s, s, side="left"))
        head = self.poses[:k]
        return TrackedPath(np.concatenate([head, other.poses]), np.concatenate([self.s[:k], s + other.s]))


@dataclass(frozen=True)
class Tracker:
    """Curvature feedforward with ``preview`` [s] plus feedback ``k_lat`` [1/m^2] on the lateral error and
    ``k_head`` [1/m] on the heading error (rear-axle kinematics: commanded curvature
    ``kappa_ref - k_lat * e - k_head * e_theta``)."""

    preview: float = 0.25
    k_lat: float = 0.35
    k_head: float = 1.1

    def steer(self, state: CarState, path: TrackedPath, s: float, lat: float, heading: float,
              vehicle: Vehicle) -> float:
        """Steering angle [rad] command for ``state`` at arc length ``s`` of ``path`` with lateral error
        ``lat`` [m] and the path's heading ``heading`` [rad] there."""
        ahead = path.at(s + max(state.v, 0.5) * self.preview)
        e_th = float(wrap_angle(state.theta - heading))
        kappa = ahead[3] - self.k_lat * lat - self.k_head * math.sin(e_th)
        return math.atan(vehicle.wheelbase * kappa)
