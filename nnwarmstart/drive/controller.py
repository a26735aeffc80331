"""Tracking a plan on a kinematic bicycle: the model, a speed profile from the curvature, a path tracker.

The bicycle (reference point: the centre of the rear axle, as for every pose of the project)
    ``x' = v cos(theta)``, ``y' = v sin(theta)``, ``theta' = v tan(steer) / wheelbase``, with ``v < 0``
    when reversing; the steering angle is limited to ``max_steer`` and moves at most ``steer_rate``
    [rad/s]; the speed follows the command within ``accel`` / ``decel`` [m/s^2] of its magnitude, and a
    command of the other sign first brakes the car to a stop (the speed never jumps through zero).
    :func:`step` integrates one control period exactly for a constant steering angle (an arc), so the
    simulated car is not shortcut by the integrator.
The speed profile (:func:`speed_profile`)
    At every point of the path the speed is the least of ``v_max``, ``sqrt(a_lat / |kappa|)`` (lateral
    acceleration) and ``steer_rate`` over the steering rate the curvature's change would need there; a
    backward pass keeps decelerations within ``decel`` and stops the car at the path's end, a forward pass
    keeps accelerations within ``accel`` from the current speed. It is a profile of the speed's magnitude
    along one segment of a maneuver (``v_reverse`` caps a reverse one) and stops at the segment's end: at
    every cusp.
The tracked path (:class:`TrackedPath`)
    Poses in driving order with the direction of each segment: a forward plan is one forward segment, a
    maneuver with cusps several (``starts``: the arc lengths where they begin). The loop projects the car
    on the segment it drives only (a reverse segment often runs back beside the forward one before it).
The tracker (:class:`Tracker`)
    Curvature feedforward with a short preview (the steering rate limit makes the wheel lag), plus
    feedback on the lateral and heading errors of the rear axle against the nearest point of the path
    (the kinematic error dynamics of the rear-axle model: stable for these gains at any speed). Pure
    pursuit cuts corners by design, which a path planned within centimetres of parked cars cannot afford.
    Reversing, the same law holds in the frame of the motion: with ``d = -1``, the direction of motion
    ``theta + pi``, the lateral error measured against the direction the path is driven in and the
    motion's curvature ``-kappa``, the commanded steering curvature is
    ``kappa = d * (d * kappa_ref - k_lat * e - k_head * sin(e_motion))``: both feedback signs flip against
    the forward law (linearised, ``e'' + k_head e' + k_lat e = 0`` per metre driven in either direction;
    the forward law used backwards would give ``e'' - k_head e' + k_lat e = 0``, unstable).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..footprint import Vehicle
from ..geometry import wrap_angle
from ..maneuver import Maneuver


@dataclass(frozen=True)
class CarLimits:
    """The simulated car's actuation: ``max_steer`` [rad] (default: the steering of ``kappa_max`` plus 15 %
    room for feedback), ``steer_rate`` [rad/s], ``v_max`` [m/s], ``v_reverse`` [m/s] the top speed in
    reverse, ``accel`` / ``decel`` [m/s^2] and ``a_lat`` [m/s^2] the lateral acceleration the speed
    profile allows."""

    max_steer: float | None = None
    steer_rate: float = 0.7
    v_max: float = 6.0
    accel: float = 1.5
    decel: float = 2.5
    a_lat: float = 1.6
    v_reverse: float = 2.0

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
    """One control period ``dt`` [s] of the bicycle under the commands (limits applied); ``v_cmd < 0``
    reverses, after a stop when the car moves forward."""
    lim = limits.steer_limit(vehicle)
    target = min(max(steer_cmd, -lim), lim)
    ds_max = limits.steer_rate * dt
    steer = state.steer + min(max(target - state.steer, -ds_max), ds_max)
    dv = v_cmd - state.v
    if state.v > 0.0 or (state.v == 0.0 and v_cmd >= 0.0):
        v = max(state.v + min(max(dv, -limits.decel * dt), limits.accel * dt), 0.0)
    else:  # moving backwards, or standing and told to: the mirror image
        v = min(state.v + min(max(dv, -limits.accel * dt), limits.decel * dt), 0.0)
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
                  stop_at_end: bool = True, creep: float = 0.0) -> np.ndarray:
    """Speeds (N,) [m/s] along a path at arc lengths ``s`` (N,) with curvatures ``kappa`` (N,), starting at
    ``v0`` (see the module docstring); ``creep`` [m/s]: the least speed the curvature's limits leave (a
    search's arcs jump in curvature, where the steering-rate cap alone would all but stop the car)."""
    k = np.abs(kappa)
    v = np.minimum(limits.v_max, np.sqrt(limits.a_lat / np.maximum(k, 1e-6)))
    ds = np.maximum(np.diff(s), 1e-9)
    dk = np.abs(np.diff(kappa)) / ds
    dk = np.maximum(np.concatenate([dk, dk[-1:]]), np.concatenate([dk[:1], dk]))
    # steer rate = d(atan(L k))/dt = L k' v / (1 + (L k)^2); 0.7 of the limit, the rest is the feedback's
    lk = vehicle.wheelbase * k
    rate_cap = 0.7 * limits.steer_rate * (1.0 + lk ** 2) / np.maximum(vehicle.wheelbase * dk, 1e-9)
    v = np.maximum(np.minimum(v, rate_cap), min(creep, limits.v_max))
    if stop_at_end:
        v[-1] = 0.0
    for i in range(len(v) - 2, -1, -1):
        v[i] = min(v[i], math.sqrt(v[i + 1] ** 2 + 2.0 * limits.decel * ds[i]))
    v[0] = min(v[0], max(v0, 0.0))
    for i in range(1, len(v)):
        v[i] = min(v[i], math.sqrt(v[i - 1] ** 2 + 2.0 * limits.accel * ds[i - 1]))
    return v


def _resampled(p: np.ndarray, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """Poses (M, 4) resampled by arc length at ``spacing`` [m] (linear in x, y, kappa; headings unwrapped),
    and their arc lengths."""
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
    return out, t


@dataclass(frozen=True, eq=False)
class TrackedPath:
    """A path to follow in the map's frame: ``poses`` (N, 4) x, y, theta, kappa in driving order at arc
    lengths ``s`` (N,) [m], at most about 0.1 m apart; its segments begin at the arc lengths ``starts``
    (the first at 0, the others at cusps, each a pose of ``poses``) and are driven in ``directions`` (+1
    forward, -1 reverse). Headings are the car's (in a reverse segment it points away from its motion)."""

    poses: np.ndarray
    s: np.ndarray
    starts: np.ndarray = field(default_factory=lambda: np.zeros(1))
    directions: tuple[int, ...] = (1,)

    @classmethod
    def from_poses(cls, poses: np.ndarray, spacing: float = 0.1) -> "TrackedPath":
        """Resample poses (M, 4) by arc length at ``spacing`` [m] (linear in x, y, kappa; headings
        unwrapped); poses (M, 5) with a direction column (a maneuver's, :attr:`Maneuver.poses`) segment by
        segment, each cusp kept exactly."""
        p = np.asarray(poses, dtype=float)
        if p.shape[1] < 5:
            out, t = _resampled(p[:, :4], spacing)
            return cls(out, t)
        segs = Maneuver.from_poses(p).segments
        rows, arcs, starts = [], [], []
        offset = 0.0
        for i, seg in enumerate(segs):
            out, t = _resampled(seg.poses(), spacing)
            if i:
                out, t = out[1:], t[1:]
            starts.append(offset)
            rows.append(out)
            arcs.append(t + offset)
            offset = float(arcs[-1][-1])
        return cls(np.concatenate(rows), np.concatenate(arcs), np.array(starts),
                   tuple(int(seg.direction) for seg in segs))

    @property
    def length(self) -> float:
        """Length [m]."""
        return float(self.s[-1])

    @property
    def cusps(self) -> int:
        """Cusps: the segments less one."""
        return len(self.directions) - 1

    def segment(self, s: float) -> tuple[float, float, int]:
        """(start, end [m], direction) of the segment driven at arc length ``s`` (at a cusp: the one that
        leaves it)."""
        k = int(np.clip(np.searchsorted(self.starts, s + 1e-9, side="right") - 1, 0, len(self.starts) - 1))
        end = float(self.starts[k + 1]) if k + 1 < len(self.starts) else self.length
        return float(self.starts[k]), end, self.directions[k]

    def project(self, x: float, y: float, near: float | None = None, window: float = 6.0,
                within: tuple[float, float] | None = None) -> tuple[float, float, float]:
        """(arc length [m], signed lateral error [m], heading of the path's motion [rad]) of the path point
        nearest ``(x, y)`` (searched within ``window`` [m] of ``near`` when given, and within the arc
        lengths ``within`` when given: one segment)."""
        lo, hi = 0, len(self.s) - 1
        if near is not None:
            lo = int(np.searchsorted(self.s, near - window))
            hi = min(int(np.searchsorted(self.s, near + window)), len(self.s) - 1)
        if within is not None:
            lo = max(lo, int(np.searchsorted(self.s, within[0] - 1e-9)))
            hi = min(hi, max(int(np.searchsorted(self.s, within[1] + 1e-9)) - 1, 1))
        if near is not None or within is not None:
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
        n = max(int(np.searchsorted(self.starts, self.s[k - 1] - 1e-9, side="left")), 1)
        return TrackedPath(self.poses[:k], self.s[:k], self.starts[:n], self.directions[:n])

    def joined(self, s: float, other: "TrackedPath") -> "TrackedPath":
        """This path up to arc length ``s`` [m], then ``other`` (which starts where this one is at ``s``); a
        cusp at ``s`` when ``other`` leaves it in the other direction."""
        k = int(np.searchsorted(self.s, s, side="left"))
        head = self.poses[:k]
        n = max(int(np.searchsorted(self.starts, s - 1e-9, side="left")), 1)
        starts, dirs = list(self.starts[:n]), list(self.directions[:n])
        for a, d in zip(other.starts, other.directions):
            if d != dirs[-1]:
                starts.append(s + float(a))
                dirs.append(d)
        return TrackedPath(np.concatenate([head, other.poses]), np.concatenate([self.s[:k], s + other.s]),
                           np.array(starts), tuple(dirs))


@dataclass(frozen=True)
class Tracker:
    """Curvature feedforward with ``preview`` [s] plus feedback ``k_lat`` [1/m^2] on the lateral error and
    ``k_head`` [1/m] on the heading error (rear-axle kinematics: commanded curvature
    ``kappa_ref - k_lat * e - k_head * e_theta`` forward, the same law in the frame of the motion in
    reverse: see the module docstring)."""

    preview: float = 0.25
    k_lat: float = 0.35
    k_head: float = 1.1

    def steer(self, state: CarState, path: TrackedPath, s: float, lat: float, heading: float,
              vehicle: Vehicle, direction: int = 1, end: float | None = None) -> float:
        """Steering angle [rad] command for ``state`` at arc length ``s`` of ``path`` with lateral error
        ``lat`` [m] and the heading of the path's motion ``heading`` [rad] there (as
        :meth:`TrackedPath.project` gives them), driving in ``direction`` (+1, -1) on a segment that ends
        at arc length ``end`` (the preview stops there: the curvature may jump at a cusp)."""
        reach = s + max(abs(state.v), 0.5) * self.preview
        ahead = path.at(reach if end is None else min(reach, end))
        motion = state.theta if direction > 0 else state.theta + math.pi
        e_th = float(wrap_angle(motion - heading))
        kappa = direction * (direction * ahead[3] - self.k_lat * lat - self.k_head * math.sin(e_th))
        return math.atan(vehicle.wheelbase * kappa)
