"""The closed loop: route -> local goal inside the window -> plan -> track -> replan (docs/design.md §17).

It sits above the facade and uses :class:`nnwarmstart.Planner` as any user would (``plan(grid, start,
goal)`` on the whole map; the planner crops it).

One control period (``DriveConfig.dt``) of simulated time
    The car (:mod:`nnwarmstart.drive.controller`: a kinematic bicycle with steering angle and rate limits)
    follows the current plan with the tracker at the speed profile's speed.
The map the planner sees
    Its obstacles grown by ``DriveConfig.inflate`` (0.15 m): the planner's plans may pass within
    millimetres of an obstacle, and the tracker follows them within a few centimetres, so a margin keeps
    the driven footprint clear. Everything that judges (validity, collisions, clearance) uses the real map.
At the replanning rate (``DriveConfig.replan_hz``, of simulated time)
    The remaining plan is checked against the map (its footprints, exactly, every 0.25 m) and the car's
    lateral error against it. A plan that is still valid and reaches at least ``keep_horizon`` metres ahead
    (or ends at the goal) is kept: fewer jumps, fewer calls. Otherwise the car replans from the predicted
    pose: the pose the current plan reaches after ``latency`` seconds at the current speed (with its
    curvature as the start curvature, so the steering stays continuous), and the new plan is joined to
    the current one there. Without a valid plan it replans from where the car is. Local goals
    (:func:`local_goal_candidates`): the route's point ``lookahead`` metres of arc ahead, heading along the
    route, inside the network's window and with its footprint clear of the map by ``goal_clearance``;
    where it is not, nearby points beside the route and then points further back along it. The final goal
    itself once it is within the lookahead.
Reversing (``DriveConfig.reverse``)
    ``"never"`` (the default): every plan is forward (``Planner.plan(..., reverse="never")``) and the route
    leaves the start and reaches the goal along their headings. ``"auto"``: the route is that forward one
    where one exists, else the plain shortest route (the goal may then be reached by a maneuver: a
    three-point turn, a parking bay); the planner is called with ``reverse="auto"`` (forward first, the
    reversing search only when that fails) whenever the car can stop at the replanning pose (a plan that
    begins in reverse needs a stop there), else with ``"never"``. A plan with cusps is tracked segment by
    segment: the speed profile stops the car at every cusp, the car waits there until its steering is
    within ``cusp_steer`` of the next segment's command, then drives the next segment (backwards at a
    negative speed in a reverse one). While a cusp or a reverse segment lies ahead, the loop does not
    replan from a predicted pose in the middle of the maneuver: the plan is kept while its rest is free
    and the car within ``max_deviation`` of it; otherwise the car stops on it (before the obstacle by
    ``stop_margin``, at the next cusp, or within its braking distance) and replans from where it stands.
    Once the car drives the plan's last segment forward, the loop replans as above.
Blocked
    A plan whose rest runs into an obstacle (one of ``DriveConfig.appear``, say) is replaced at the next tick;
    when no new plan is found the car follows it to ``stop_margin`` before the obstacle and stops there.
    When no plan is found the car keeps the valid rest of its plan (the speed profile stops it at its end)
    and tries again at every replanning tick; after ``blocked_timeout`` seconds standing still it gives up.
The end
    ``reached`` when the car stands within ``goal_tolerance`` (1 m, 0.3 rad) of the goal.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any, Callable, Iterator

import numpy as np

from ..collision import footprints_collide, grown_corners
from ..errors import GoalError, InputError, PoseError
from ..footprint import Vehicle
from ..geometry import Pose, as_pose, wrap_angle
from ..grid import LOCAL_EXTENT, OccupancyGrid
from .controller import CarLimits, CarState, TrackedPath, Tracker, speed_profile, step
from .route import Route, RouteConfig, plan_route

if TYPE_CHECKING:
    from ..planner import Planner


#: The values of ``DriveConfig.reverse``.
DRIVE_REVERSE_MODES = ("never", "auto")


@dataclass(frozen=True)
class DriveConfig:
    """The loop's settings: ``dt`` [s] control period; ``replan_hz`` [1/s of simulated time];
    ``lookahead`` [m of route arc] to the local goal and ``min_lookahead`` the closest it backs off to;
    ``keep_horizon`` [m]: a valid plan reaching at least this far ahead is kept; ``latency`` [s]: how far
    ahead the replanning pose is predicted; ``goal_clearance`` [m] a local goal's footprint keeps from
    obstacles; ``max_deviation`` [m] of lateral error after which a plan is dropped; ``goal_tolerance``
    (m, rad); ``blocked_timeout`` [s]; ``max_time`` [s] of simulated time (None: 3 s per metre of route at
    ``v_max``, plus 60 s); ``budget_ms``: the planner's CPU budget per plan (None: its default);
    ``tries`` local goals tried per replanning tick; ``inflate`` [m]: the planner sees the map's obstacles
    grown by this much (a safety margin the planner itself does not offer; 0: none), while validity and the
    summary judge the real map; ``stop_margin`` [m]: how far before an obstacle on
    its plan the car stops when no new plan is found; ``appear``: ``(t, (xmin, xmax, ymin, ymax))`` boxes [s, m] that
    appear on the map at simulated time ``t`` (a car pulling out), seen by the loop from then on; ``limits`` and ``tracker``: the car and its controller;
    ``route``: the global route's settings; ``reverse``: ``"never"`` or ``"auto"`` (plans with cusps, see
    the module docstring); ``cusp_tolerance`` [m]: the car standing this close to a cusp drives on into
    the next segment (half a segment shorter than twice this); ``cusp_steer`` [rad]: there it waits until its steering angle is this close to the
    command; ``creep`` [m/s]: the least speed of the profile along a plan with cusps (its arcs' curvature
    jumps would all but stop the car)."""

    dt: float = 0.04
    replan_hz: float = 5.0
    lookahead: float = 18.0
    min_lookahead: float = 5.0
    keep_horizon: float = 11.0
    latency: float = 0.2
    goal_clearance: float = 0.2
    max_deviation: float = 0.5
    goal_tolerance: tuple[float, float] = (1.0, 0.3)
    blocked_timeout: float = 12.0
    max_time: float | None = None
    budget_ms: float | None = None
    tries: int = 3
    inflate: float = 0.15
    stop_margin: float = 1.5
    appear: tuple[tuple[float, tuple[float, float, float, float]], ...] = ()
    limits: CarLimits = field(default_factory=CarLimits)
    tracker: Tracker = field(default_factory=Tracker)
    route: RouteConfig = field(default_factory=RouteConfig)
    reverse: str = "never"
    cusp_tolerance: float = 0.3
    cusp_steer: float = 0.1
    creep: float = 0.15

    def __post_init__(self) -> None:
        if self.reverse not in DRIVE_REVERSE_MODES:
            raise InputError(f"DriveConfig.reverse must be one of {', '.join(DRIVE_REVERSE_MODES)}, got {self.reverse!r}")
        for name in ("cusp_tolerance", "cusp_steer", "creep"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise InputError(f"DriveConfig.{name} must be a positive number, got {v!r}")
        for name in ("dt", "replan_hz", "lookahead", "min_lookahead", "keep_horizon", "blocked_timeout"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise InputError(f"DriveConfig.{name} must be a positive number, got {v!r}")
        if self.min_lookahead > self.lookahead:
            raise InputError("DriveConfig.min_lookahead must not exceed lookahead")


@dataclass(frozen=True)
class PlanEvent:
    """One call of the planner: simulated time ``t`` [s], CPU time ``cpu_ms`` of the call, the plan's
    ``status``, the local ``goal`` asked for, whether it was ``accepted``, the ``reverse`` mode asked for
    and the plan's ``cusps``."""

    t: float
    cpu_ms: float
    status: str
    goal: Pose
    accepted: bool
    reverse: str = "never"
    cusps: int = 0


@dataclass(frozen=True, eq=False)
class DriveResult:
    """A simulated drive.

    ``trajectory`` (T, 6): t [s], x [m], y [m], theta [rad], v [m/s], steer [rad] every ``dt``;
    ``lateral_error`` (T,) [m] against the plan being tracked (NaN while there is none); ``route``;
    ``events``: every planner call; ``plans``: ``(t, poses (M, 4))`` each time the tracked plan changed
    (``(M, 5)`` with a direction column for a plan with cusps); ``reached``; ``reason``: why the drive ended
    (``reached``, ``blocked``, ``time_limit``); ``wall_s`` and ``cpu_s``: the loop's wall and CPU time
    (planner included), ``sim_s``: simulated time; ``cusps``: the cusps of its plans the loop passed
    (the car stood at the cusp and took the next segment; one whose segment it already stood at the end
    of is passed without moving: the summary's ``cusps`` counts the changes of the driven direction)."""

    trajectory: np.ndarray
    lateral_error: np.ndarray
    route: Route
    events: tuple[PlanEvent, ...]
    plans: tuple[tuple[float, np.ndarray], ...]
    reached: bool
    reason: str
    start: Pose
    goal: Pose
    wall_s: float
    cpu_s: float
    appear: tuple[tuple[float, tuple[float, float, float, float]], ...] = ()
    cusps: int = 0

    @property
    def sim_s(self) -> float:
        """Simulated time [s]."""
        return float(self.trajectory[-1, 0])

    def summary(self, grid: OccupancyGrid, vehicle: Vehicle) -> dict[str, Any]:
        """What users judge, as plain numbers: completion, collisions and minimum clearance of the driven
        footprints by the exact checker (``eval.collision``, python-fcl boxes) on ``grid`` at poses at most
        0.05 m apart, lateral tracking error, replanning count and CPU latency, route length, cusps driven
        (changes of the driven direction), cusps of the plans passed, distance driven in reverse, timing."""
        from eval.collision import CollisionWorld

        from ..raster import crop_grid

        traj = self.trajectory
        dense = _densify(traj[:, 1:4], 0.05)
        reach = vehicle.length + 2.0
        around = crop_grid(grid, (dense[:, 0].min() - reach, dense[:, 0].max() + reach,
                                  dense[:, 1].min() - reach, dense[:, 1].max() + reach))
        world = CollisionWorld(around)
        hits = world.collides(dense, vehicle) | ~world.inside_map(dense, vehicle)
        clearance, _ = world.min_clearance(dense, vehicle)
        t_dense = np.interp(np.arange(len(dense)), np.linspace(0, len(dense) - 1, len(traj)), traj[:, 0])
        for t_box, box in self.appear:  # an obstacle counts from the moment it appeared
            after = t_dense >= t_box
            if after.any():
                late = CollisionWorld(around.with_box(*box))
                hits[after] |= late.collides(dense[after], vehicle)
                clearance = min(clearance, late.min_clearance(dense[after], vehicle)[0])
        lat = np.abs(self.lateral_error[np.isfinite(self.lateral_error)])
        ms = np.array([e.cpu_ms for e in self.events]) if self.events else np.zeros(1)
        end = traj[-1]
        steps = np.hypot(*np.diff(traj[:, 1:3], axis=0).T)
        driven = float(np.sum(steps))
        return {
            "reached": bool(self.reached),
            "reason": self.reason,
            "collisions": int(hits.sum()),
            "checked_poses": int(len(dense)),
            "min_clearance_m": float(clearance),
            "lateral_error_mean_m": float(lat.mean()) if lat.size else math.nan,
            "lateral_error_max_m": float(lat.max()) if lat.size else math.nan,
            "replans": int(len(self.events)),
            "plans_accepted": int(sum(e.accepted for e in self.events)),
            "plan_ms_p50": float(np.percentile(ms, 50)),
            "plan_ms_p99": float(np.percentile(ms, 99)),
            "plan_ms_max": float(ms.max()),
            "route_length_m": float(self.route.length),
            "driven_m": driven,
            "reverse_m": float(np.sum(steps[(traj[:-1, 4] + traj[1:, 4]) < 0])),
            "cusps": _direction_changes(traj[:, 4]),
            "cusps_passed": int(self.cusps),
            "plans_with_cusps": int(sum(e.accepted and e.cusps > 0 for e in self.events)),
            "goal_error_m": float(math.hypot(end[1] - self.goal.x, end[2] - self.goal.y)),
            "goal_heading_error_rad": float(abs(wrap_angle(end[3] - self.goal.theta))),
            "sim_s": self.sim_s,
            "wall_s": float(self.wall_s),
            "cpu_s": float(self.cpu_s),
            "realtime_factor_wall": self.sim_s / max(self.wall_s, 1e-9),
            "realtime_factor_cpu": self.sim_s / max(self.cpu_s, 1e-9),
        }


def _direction_changes(v: np.ndarray, still: float = 0.05) -> int:
    """How often the driven direction changes along speeds ``v`` [m/s] (the speeds within ``still`` of 0
    left out)."""
    moving = np.sign(v[np.abs(v) > still])
    return int(np.sum(moving[1:] != moving[:-1]))


def _densify(poses: np.ndarray, spacing: float) -> np.ndarray:
    """Poses (M, 3) with linear in-between poses so that consecutive ones are at most ``spacing`` apart."""
    out = [poses[:1]]
    for a, b in zip(poses[:-1], poses[1:]):
        n = int(math.ceil(math.hypot(*(b[:2] - a[:2])) / spacing))
        if n > 1:
            t = (np.arange(1, n) / n)[:, None]
            mid = a + t * (b - a)
            mid[:, 2] = wrap_angle(a[2] + t[:, 0] * wrap_angle(b[2] - a[2]))
            out.append(mid)
        out.append(b[None])
    return np.concatenate(out)


def in_window(frame: Pose, pose: Pose, min_distance: float) -> bool:
    """Whether ``pose`` lies inside the network's window around ``frame`` and at least ``min_distance``
    [m] from it (the planner's refusals, checked before asking it)."""
    g = pose.relative_to(frame)
    x0, x1, y0, y1 = LOCAL_EXTENT
    return g.x > 0.5 and x0 <= g.x <= x1 and y0 <= g.y <= y1 and math.hypot(g.x, g.y) >= min_distance


def local_goal_candidates(route: Route, s_route: float, frame: Pose, goal: Pose, grid: OccupancyGrid,
                          vehicle: Vehicle, cfg: DriveConfig, min_distance: float) -> Iterator[tuple[Pose, bool]]:
    """Local goals to plan to from ``frame``, best first, each with whether it is the final ``goal``."""
    if route.length - s_route <= cfg.lookahead + 1.0 and in_window(frame, goal, min_distance):
        yield goal, True
    s_far = min(s_route + cfg.lookahead, route.length - 1.0)
    s = s_far
    while s >= s_route + cfg.min_lookahead - 1e-9:
        base = route.pose_at(s)
        for off in (0.0, 0.5, -0.5, 1.0, -1.0):
            p = Pose(base.x - math.sin(base.theta) * off, base.y + math.cos(base.theta) * off, base.theta)
            if not in_window(frame, p, min_distance):
                continue
            corners = grown_corners(vehicle, np.array([[p.x, p.y, p.theta]]), cfg.goal_clearance)[0]
            if not grid.contains(corners).all() or grid.rectangle_collides(corners):
                continue
            yield p, False
            break
        s -= 2.0


def drive(planner: "Planner", grid: OccupancyGrid, start: Any, goal: Any, config: DriveConfig | None = None,
          progress: Callable[[float, float], None] | None = None) -> DriveResult:
    """Drive the car from ``start`` to ``goal`` (map frame) on ``grid`` with ``planner``; ``progress(s, L)``
    is called with the route arc length reached and the route's length. Bad input (poses off the map, a
    goal no route reaches) raises a typed error; a drive that does not arrive is a result that says why."""
    cfg = DriveConfig() if config is None else config
    if not isinstance(grid, OccupancyGrid):
        raise InputError(f"grid must be an OccupancyGrid, got {type(grid).__name__}")
    start, goal = as_pose(start, "start"), as_pose(goal, "goal")
    vehicle = planner.vehicle
    for name, pose in (("start", start), ("goal", goal)):
        if not grid.contains_point(pose.x, pose.y):
            raise PoseError(f"{name} ({pose.x:.2f}, {pose.y:.2f}) is off the map")
        if grid.rectangle_collides(vehicle.corners(np.array([pose.x, pose.y, pose.theta]))):
            raise PoseError(f"{name} footprint is in collision or leaves the map")
    w0, c0 = time.perf_counter(), time.process_time()
    try:
        route = plan_route(grid, start, goal, vehicle, cfg.route)
    except InputError:
        if cfg.reverse == "never":
            raise
        route = plan_route(grid, start, goal, vehicle, cfg.route, forward_only=False)
    seen = inflated(grid, cfg.inflate)
    limits, tracker = cfg.limits, cfg.tracker
    min_distance = planner.options.min_goal_distance + 0.5
    max_time = cfg.max_time if cfg.max_time is not None else 3.0 * route.length / limits.v_max + 60.0
    period = 1.0 / cfg.replan_hz
    state = CarState(start.x, start.y, start.theta, 0.0, 0.0)
    path: TrackedPath | None = None
    seg = (0.0, 0.0, 1)  # the segment of the path being driven: start, end [m], direction
    prof_s = prof_v = np.zeros(1)
    ends_at_goal = aligning = False
    s_path = s_route = 0.0
    cusps = 0
    rows: list[tuple[float, ...]] = []
    lateral: list[float] = []
    events: list[PlanEvent] = []
    plans: list[tuple[float, np.ndarray]] = []
    t, next_tick, still_since = 0.0, 0.0, None
    reason = "time_limit"
    tol_d, tol_th = cfg.goal_tolerance
    pending = sorted(cfg.appear)
    heading = start.theta
    while True:
        lat = math.nan
        if path is not None:
            s_path, lat, heading = path.project(state.x, state.y, near=s_path, within=seg[:2])
            # a segment shorter than twice the tolerance is driven at least half way
            near_cusp = s_path >= seg[1] - min(cfg.cusp_tolerance, 0.5 * (seg[1] - seg[0]))
            if seg[1] < path.length and near_cusp and abs(state.v) < 0.05:
                seg = path.segment(seg[1])  # stopped at the cusp: on into the next segment
                cusps += 1
                aligning = True
                s_path, lat, heading = path.project(state.x, state.y, near=seg[0], within=seg[:2])
                prof_s, prof_v = _profile_from(path, s_path, 0.0, seg, vehicle, limits, cfg.creep)
        s_route = route.project(state.x, state.y, near=s_route)
        if progress is not None:
            progress(s_route, route.length)
        rows.append((t, state.x, state.y, state.theta, state.v, state.steer))
        lateral.append(lat)
        close = math.hypot(state.x - goal.x, state.y - goal.y) <= tol_d and abs(wrap_angle(state.theta - goal.theta)) <= tol_th
        # a maneuver is driven to its end (its last segment may be a short one within the tolerance)
        done = path is None or (seg[1] >= path.length and (not path.cusps or s_path >= path.length - cfg.cusp_tolerance))
        if close and abs(state.v) < 0.05 and done:
            reason = "reached"
            break
        if t >= max_time:
            break
        while pending and pending[0][0] <= t:
            x0, x1, y0, y1 = pending.pop(0)[1]
            grid = grid.with_box(x0, x1, y0, y1)
            m = cfg.inflate
            seen = seen.with_box(x0 - m, x1 + m, y0 - m, y1 + m)
        if t >= next_tick - 1e-9:
            next_tick += period
            tracking = path is not None and abs(lat) <= cfg.max_deviation
            free = path is None or (seg[2] > 0 and seg[1] >= path.length)  # no cusp ahead, driving forward
            changed = False
            if free and state.v > -0.05:
                s_hit = _first_hit(grid, vehicle, path, s_path) if tracking else None
                if not tracking or s_hit is not None or (not ends_at_goal and path.length - s_path < cfg.keep_horizon):
                    s_join = min(s_path + max(state.v, 0.0) * cfg.latency, path.length) if tracking else 0.0
                    join = tracking and (s_hit is None or s_hit > s_join + 1.0)
                    if join:
                        here = path.at(s_join)
                        frame = Pose(float(here[0]), float(here[1]), float(here[2]), float(here[3]))
                    else:
                        frame = _here(state, vehicle)
                    # a plan may begin in reverse only where the car can stop
                    room = (s_join - s_path if join else 0.0) + 0.02
                    mode = cfg.reverse if state.v ** 2 / (2.0 * limits.decel) <= room else "never"
                    found = _replan(planner, grid, seen, route, s_route, frame, goal, vehicle, cfg, min_distance, t,
                                    events, mode)
                    changed = True
                    if found is not None:
                        new, ends_at_goal = found
                        path = path.joined(s_join, new) if join else new
                        if not join:
                            seg, s_path = (0.0, 0.0, 1), 0.0
                        plans.append((t, _plan_poses(new)))
                    elif s_hit is not None and s_hit - cfg.stop_margin > s_path:
                        path, ends_at_goal = path.truncated(s_hit - cfg.stop_margin), False  # stop short of the obstacle
                    elif not tracking or s_hit is not None:
                        path, ends_at_goal = None, False
                    else:
                        changed = False
            elif not free:
                # in a maneuver: keep it, or stop on it and plan again from where the car stands
                s_hit = _first_hit(grid, vehicle, path, s_path)
                standing = abs(state.v) < 0.05
                at_end = standing and not ends_at_goal and s_path >= path.length - cfg.cusp_tolerance
                if not (tracking and s_hit is None and not at_end):
                    changed = True
                    if not standing:
                        stop = seg[1]
                        if s_hit is not None:
                            stop = min(stop, s_hit - cfg.stop_margin)
                        if not tracking:
                            stop = min(stop, s_path + state.v ** 2 / (2.0 * limits.decel))
                        path, ends_at_goal = path.truncated(max(stop, s_path + 0.05)), False
                    else:
                        found = _replan(planner, grid, seen, route, s_route, _here(state, vehicle), goal, vehicle, cfg,
                                        min_distance, t, events, cfg.reverse)
                        if found is not None:
                            path, ends_at_goal = found
                            seg, s_path = (0.0, 0.0, 1), 0.0
                            plans.append((t, _plan_poses(path)))
                        elif s_hit is not None and s_hit - cfg.stop_margin > s_path:
                            path, ends_at_goal = path.truncated(s_hit - cfg.stop_margin), False
                        elif not tracking or s_hit is not None or at_end:
                            path, ends_at_goal = None, False
                        else:
                            changed = False
            if changed and path is not None:
                seg = path.segment(seg[0])
                s_path, lat, heading = path.project(state.x, state.y, near=s_path, within=seg[:2])
                prof_s, prof_v = _profile_from(path, s_path, abs(state.v), seg, vehicle, limits, cfg.creep)
        if path is None:
            v_cmd, steer_cmd = 0.0, state.steer
        else:
            lo, hi, d = seg
            v_cmd = d * float(np.interp(min(s_path + abs(state.v) * cfg.dt, hi), prof_s, prof_v))
            steer_cmd = tracker.steer(state, path, s_path, lat, heading, vehicle, d, hi)
            if ends_at_goal and s_path >= path.length - 0.05:
                v_cmd = 0.0
            if aligning:  # at a cusp: the wheel turns first (towards the command within the steering limit)
                lim = limits.steer_limit(vehicle)
                aligning = abs(min(max(steer_cmd, -lim), lim) - state.steer) > cfg.cusp_steer and abs(state.v) < 0.05
                v_cmd = 0.0 if aligning else v_cmd
        if abs(state.v) < 0.05 and abs(v_cmd) < 0.05:
            still_since = t if still_since is None else still_since
            if t - still_since > cfg.blocked_timeout:
                reason = "blocked"
                break
        else:
            still_since = None
        state = step(state, v_cmd, steer_cmd, cfg.dt, vehicle, limits)
        t = round(t + cfg.dt, 9)
    close = reason == "reached"
    return DriveResult(np.array(rows), np.array(lateral), route, tuple(events), tuple(plans), close, reason, start, goal,
                       time.perf_counter() - w0, time.process_time() - c0, tuple(sorted(cfg.appear)), cusps)


def _here(state: CarState, vehicle: Vehicle) -> Pose:
    """The car's pose, with the curvature of its steering angle (within the vehicle's limit)."""
    k0 = math.tan(state.steer) / vehicle.wheelbase
    return Pose(state.x, state.y, state.theta, float(np.clip(k0, -vehicle.kappa_max, vehicle.kappa_max)))


def _plan_poses(path: TrackedPath) -> np.ndarray:
    """A plan's poses (M, 4), with a direction column (M, 5) when it has cusps."""
    if not path.cusps and path.directions[0] > 0:
        return path.poses
    k = np.clip(np.searchsorted(path.starts, path.s + 1e-9, side="right") - 1, 0, len(path.starts) - 1)
    return np.column_stack([path.poses, np.asarray(path.directions, dtype=float)[k]])


def _profile_from(path: TrackedPath, s_now: float, v_now: float, seg: tuple[float, float, int], vehicle: Vehicle,
                  limits: CarLimits, creep: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Arc lengths and speeds (magnitudes) along the segment ``seg`` (start, end, direction) of ``path``:
    the curvature profile from ``s_now`` on (starting at ``v_now`` [m/s], at most ``v_reverse`` in reverse,
    at least ``creep`` on a path with cusps or in reverse, stopping at the segment's end), and ``v_now``
    before it (already driven)."""
    a = int(np.searchsorted(path.s, seg[0] - 1e-9))
    b = int(np.searchsorted(path.s, seg[1] + 1e-9))
    s = path.s[a:b]
    if seg[2] < 0:
        limits = replace(limits, v_max=min(limits.v_max, limits.v_reverse))
    creep = creep if path.cusps or seg[2] < 0 else 0.0
    k = int(np.searchsorted(s, s_now))
    v = np.full(len(s), v_now)
    if k < len(s) - 1:
        v[k:] = speed_profile(s[k:], path.poses[a + k:b, 3], max(v_now, 0.8), vehicle, limits, creep=creep)
    else:
        v[:] = 0.0
    return s, v


def _first_hit(grid: OccupancyGrid, vehicle: Vehicle, path: TrackedPath, s_now: float) -> float | None:
    """Arc length [m] of the first pose of ``path`` from ``s_now`` on whose footprint touches an occupied cell
    (exact footprints every 0.3 m), or None when the rest of the path is clear."""
    k = int(np.searchsorted(path.s, s_now, side="right"))
    s = np.concatenate([[s_now], path.s[k:]])[::3]
    hits = footprints_collide(grid, vehicle, path.after(s_now)[::3, :3])
    return float(s[int(np.argmax(hits))]) if hits.any() else None


def inflated(grid: OccupancyGrid, margin: float) -> OccupancyGrid:
    """``grid`` with every cell whose centre lies within ``margin`` [m] + half a cell diagonal of an occupied
    cell's centre occupied: its obstacles grown by at least ``margin`` (``grid`` itself for ``margin <= 0``)."""
    if margin <= 0:
        return grid
    from scipy.ndimage import distance_transform_edt

    dist = distance_transform_edt(~np.asarray(grid.occupied)) * grid.resolution
    return OccupancyGrid(dist <= margin + grid.resolution * math.sqrt(0.5), grid.resolution, grid.origin)


def _replan(planner: "Planner", grid: OccupancyGrid, seen: OccupancyGrid, route: Route, s_route: float, frame: Pose,
            goal: Pose, vehicle: Vehicle, cfg: DriveConfig, min_distance: float, t: float, events: list[PlanEvent],
            reverse: str = "never") -> tuple[TrackedPath, bool] | None:
    """Plan from ``frame`` to the best local goal that the planner solves (at most ``cfg.tries`` calls), on
    the inflated map ``seen``; where the inflated map refuses the start or goal (a footprint inside the
    margin), on the real ``grid``; ``reverse``: the planner's mode (a maneuver is tracked with its
    cusps)."""
    tried = 0
    for local, final in local_goal_candidates(route, route.project(frame.x, frame.y, near=s_route), frame, goal,
                                              grid, vehicle, cfg, min_distance):
        if tried >= cfg.tries:
            break
        tried += 1
        c = time.thread_time()
        try:
            try:
                result = planner.plan(seen, frame, local, budget_ms=cfg.budget_ms, reverse=reverse)
            except PoseError as exc:
                if seen is grid or isinstance(exc, GoalError):
                    raise
                result = planner.plan(grid, frame, local, budget_ms=cfg.budget_ms, reverse=reverse)
        except (GoalError, PoseError):
            events.append(PlanEvent(t, (time.thread_time() - c) * 1e3, "refused", local, False, reverse))
            continue
        ok = result.ok
        events.append(PlanEvent(t, (time.thread_time() - c) * 1e3, result.status, local, ok, reverse,
                                result.cusps if ok else 0))
        if ok:
            poses = result.poses if result.maneuver is None else result.maneuver.poses
            return TrackedPath.from_poses(poses), final
    return None
