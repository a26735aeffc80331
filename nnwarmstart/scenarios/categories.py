"""The six maneuver categories: for each, a reference path (drawn first) and a world around it.

Every category has ``path(rng, kappa0, rate, limit) -> (CurvatureProfile, params)`` and
``furnish(world, params)``; the generator checks the path against the window and the goal rules,
builds the :class:`~nnwarmstart.scenarios.world.World` and lets the category furnish it.
Coordinates are the start frame (metres, radians): start at the origin heading +x.
"""

from __future__ import annotations

import math
from typing import Any, Callable

import numpy as np

from .paths import CurvatureProfile, integrate
from .world import XC, World

Params = dict[str, Any]


# ---------------------------------------------------------------- shared road pieces
def road_coords(kr: float, X: np.ndarray, Y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lateral offset (left +) and arc length of the points ``(X, Y)`` w.r.t. the road arc of curvature
    ``kr`` through the origin heading +x (a straight road along x when ``kr`` is ~0)."""
    if abs(kr) < 1e-4:
        return Y, X
    a = kr * X
    b = 1.0 - kr * Y
    return (1.0 - np.hypot(a, b)) / kr, np.arctan2(a, b) / kr


def road_point(kr: float, sa: float, lat: float) -> tuple[float, float, float]:
    """World point and heading at arc length ``sa`` and lateral offset ``lat`` of the road arc."""
    if abs(kr) < 1e-4:
        return sa, lat, 0.0
    phi = kr * sa
    x = math.sin(phi) / kr - lat * math.sin(phi)
    y = (1 - math.cos(phi)) / kr + lat * math.cos(phi)
    return x, y, phi


def _intervals(rng: np.random.Generator, lo: float, hi: float, mean_on: float, mean_off: float) -> list[tuple[float, float]]:
    """Random 'on' intervals covering part of [lo, hi] (building fronts, kerb pieces)."""
    out = []
    t = lo - rng.uniform(0, mean_on)
    while t < hi:
        on = rng.exponential(mean_on) + 1.0
        out.append((t, t + on))
        t += on + rng.exponential(mean_off)
    return out


def _in_intervals(values: np.ndarray, spans: list[tuple[float, float]]) -> np.ndarray:
    m = np.zeros(values.shape, dtype=bool)
    for a, b in spans:
        m |= (values >= a) & (values < b)
    return m


def furnish_roadside(world: World, lat: np.ndarray, sa: np.ndarray, edge: float, side: int, kr: float,
                     parking: float, sa_range: tuple[float, float]) -> None:
    """One side of a road: kerb at lateral ``edge`` (signed), optional parking lane of width
    ``parking`` inside it with parked cars, then a sidewalk and buildings, fences or trees."""
    rng = world.rng
    lo, hi = sa_range
    out = np.where((sa >= lo) & (sa <= hi), side * (lat - edge), -1.0)  # > 0 beyond the kerb
    if rng.random() < 0.85:
        kerb = (out > 0) & (out <= 0.2 * rng.integers(1, 3))
        if rng.random() < 0.5:
            kerb &= _in_intervals(sa, _intervals(rng, lo, hi, 12.0, 3.0))
        world.occ |= kerb
    walk = rng.uniform(1.2, 4.5)
    style = rng.random()
    if style < 0.55:
        fronts = _in_intervals(sa, _intervals(rng, lo, hi, 10.0, 4.0))
        world.occ |= (out > walk + 0.8 * world_noise(world)) & fronts
    elif style < 0.8:
        fence = (out > walk) & (out <= walk + 0.2 * rng.integers(1, 3))
        world.occ |= fence & _in_intervals(sa, _intervals(rng, lo, hi, 15.0, 2.0))
        world.occ |= (out > walk + rng.uniform(3.0, 8.0)) & (rng.random() < 0.7)
    if rng.random() < 0.5:
        t = lo + rng.uniform(0, 6)
        while t < hi:
            x, y, _ = road_point(kr, t, edge + side * walk * rng.uniform(0.3, 0.7))
            world.place("disc", x, y, length=rng.uniform(0.4, 1.2))
            t += rng.uniform(4.0, 10.0)
    if parking > 0:
        t = lo + rng.uniform(-2.0, 3.0)
        while t < hi:
            length = rng.uniform(4.0, 4.9)
            if rng.random() < 0.75:
                centre = edge - side * (parking / 2 + rng.normal(0, 0.12))
                x, y, h = road_point(kr, t + length / 2, centre)
                push = (side * math.sin(h), -side * math.cos(h))
                world.car(x, y, h, push=push, tight=rng.random() < 0.3, big=rng.random() < 0.1)
            t += length + rng.uniform(0.6, 4.0)


def _road(world: World, kr: float, right: float, left: float, park_r: float, park_l: float) -> None:
    lat, sa = road_coords(kr, world.X, world.Y)
    length = float(world.window.s_near.max())
    end = 45.0 if abs(kr) < 0.04 else min(length + world.rng.uniform(3.0, 12.0), (math.pi - 0.2) / abs(kr))
    span = (-6.0, end)
    furnish_roadside(world, lat, sa, right, -1, kr, park_r, span)
    furnish_roadside(world, lat, sa, left, +1, kr, park_l, span)


# ---------------------------------------------------------------- curved road
def curved_road_path(rng: np.random.Generator, kappa0: float, rate: float, limit: float) -> tuple[CurvatureProfile, Params]:
    """Follow a lane of a road bend (or a straight road) of constant curvature."""
    if rng.random() < 0.2:
        kr = rng.uniform(-0.02, 0.02)
    else:
        kr = rng.choice([-1.0, 1.0]) * rng.uniform(0.03, 0.15)
    length = rng.uniform(8.0, 24.0)
    if abs(kr) > 1e-6:
        length = min(length, rng.uniform(0.6, 1.75) / abs(kr))
    p = CurvatureProfile(kappa0, rate, limit).ramp(kr)
    p.hold(max(length - p.length, 0.5))
    return p, {"kr": kr}


def curved_road_furnish(world: World, params: Params) -> None:
    rng = world.rng
    w = rng.uniform(2.7, 3.7)
    park_r = rng.uniform(2.0, 2.5) if rng.random() < 0.65 else 0.0
    park_l = rng.uniform(2.0, 2.5) if rng.random() < 0.35 else 0.0
    right = -(w / 2 + rng.uniform(0.05, 0.5) + park_r)
    left = w / 2 + rng.integers(0, 3) * w + rng.uniform(0.05, 0.5) + park_l
    _road(world, params["kr"], right, left, park_r, park_l)


# ---------------------------------------------------------------- intersection
def intersection_path(rng: np.random.Generator, kappa0: float, rate: float, limit: float) -> tuple[CurvatureProfile, Params]:
    """Turn left or right into a side street (60 to 100 degrees)."""
    delta = rng.choice([-1.0, 1.0]) * math.radians(rng.uniform(60.0, 100.0))
    p = CurvatureProfile(kappa0, rate, limit).ramp(0.0).hold(rng.uniform(0.0, 7.0))
    p.turn(delta - p.heading, rng.uniform(0.1, limit))
    p.hold(rng.uniform(1.0, 6.0))
    return p, {"delta": delta}


def _rounded(d1: np.ndarray, d2: np.ndarray, rho: float) -> np.ndarray:
    """Signed inward distance into the block {d1 > 0, d2 > 0} with its corner rounded (radius rho)."""
    q1 = rho - d1
    q2 = rho - d2
    return np.where((q1 > 0) & (q2 > 0), rho - np.hypot(q1, q2), np.minimum(d1, d2))


def intersection_furnish(world: World, params: Params) -> None:
    rng = world.rng
    sigma = 1.0 if params["delta"] > 0 else -1.0
    gx, gy, gth = world.poses[-1, :3]
    w = rng.uniform(2.8, 3.7)
    park_main = 2.2 if rng.random() < 0.4 else 0.0
    right = w / 2 + rng.uniform(0.1, 0.6) + park_main
    left = w / 2 + (1 if rng.random() < 0.75 else 2) * w + rng.uniform(0.1, 0.6)
    ws = rng.uniform(2.8, 3.6)
    park_side = 2.2 if rng.random() < 0.4 else 0.0
    s_right = ws / 2 + rng.uniform(0.1, 0.6) + park_side
    s_left = ws / 2 + (1 if rng.random() < 0.75 else 2) * ws + rng.uniform(0.1, 0.6)
    X, Y = world.X, world.Y
    v = -(X - gx) * math.sin(gth) + (Y - gy) * math.cos(gth)
    d_top = Y - left
    d_bot = -right - Y
    d_near, d_far = (d_top, d_bot) if sigma > 0 else (d_bot, d_top)
    d_sr = -v - s_right
    d_sl = v - s_left
    rho = rng.uniform(1.0, 7.0)
    blocks = np.maximum(_rounded(d_near, d_sr, rho), _rounded(d_near, d_sl, rho))
    cross = rng.random() < 0.5
    if cross:
        blocks = np.maximum(blocks, np.maximum(_rounded(d_far, d_sr, rho), _rounded(d_far, d_sl, rho)))
    else:
        blocks = np.maximum(blocks, d_far)
    kerb = (blocks > 0) & (blocks <= 0.2 * rng.integers(1, 3))
    world.occ |= kerb
    walk = rng.uniform(1.0, 3.5)
    irregular = 1.5 * (np.asarray(world_noise(world)) - 0.5)
    world.occ |= blocks > walk + irregular
    # parked cars along the main road (away from the junction) and along the side street
    def side_band(x: float, y: float) -> float:
        return -(x - gx) * math.sin(gth) + (y - gy) * math.cos(gth)

    if park_main > 0:
        t = rng.uniform(-3.0, 0.0)
        while t < 26.0:
            length = rng.uniform(4.0, 4.9)
            cy = -(right - park_main / 2)
            vb = side_band(t + length / 2, cy)
            if -s_right - 3.0 < vb < s_left + 3.0 or rng.random() > 0.8:
                t += length + rng.uniform(0.6, 4.0)
                continue
            world.car(t + length / 2, cy, 0.0, push=(0.0, 1.0), tight=rng.random() < 0.25)
            t += length + rng.uniform(0.6, 4.0)
    if park_side > 0:
        c, s = math.cos(gth), math.sin(gth)
        u = rng.uniform(-3.0, 1.0)
        while u < 14.0:
            length = rng.uniform(4.0, 4.9)
            lat = -(s_right - park_side / 2)
            cx = gx + c * (u + length / 2) - s * lat
            cy = gy + s * (u + length / 2) + c * lat
            beyond_main = cy > left + 2.5 if sigma > 0 else cy < -right - 2.5
            if beyond_main and rng.random() < 0.8:
                world.car(cx, cy, gth, push=(-s, c), tight=rng.random() < 0.25)
            u += length + rng.uniform(0.6, 4.0)
    for _ in range(rng.integers(0, 4)):
        world.place("disc", rng.uniform(XC[0], XC[-1]), rng.uniform(-12.0, 12.0), length=rng.uniform(0.3, 0.8))
    _scatter(world, int(rng.integers(1, 3)), near=1.0)


def world_noise(world: World) -> np.ndarray:
    """A coarse smooth random field on the world's cells, in about [0, 1], for irregular fronts and patches."""
    return world.noise(6)


# ---------------------------------------------------------------- narrow passage
def narrow_path(rng: np.random.Generator, kappa0: float, rate: float, limit: float) -> tuple[CurvatureProfile, Params]:
    """Drive through a gap, a gate or a narrow alley; the path bends gently."""
    p = CurvatureProfile(kappa0, rate, limit).ramp(rng.uniform(-0.06, 0.06)).hold(rng.uniform(1.0, 5.0))
    if rng.random() < 0.5:
        phi = rng.choice([-1.0, 1.0]) * math.radians(rng.uniform(8.0, 25.0))
        p.turn(phi - p.heading, rng.uniform(0.05, limit)).hold(rng.uniform(0.0, 3.0))
        p.turn(-p.heading + rng.normal(0, 0.1), rng.uniform(0.05, limit))
    else:
        p.turn(math.radians(rng.uniform(-45.0, 45.0)) - p.heading, rng.uniform(0.03, 0.15))
    p.hold(rng.uniform(2.0, 9.0))
    return p, {"variant": rng.choice(["corridor", "gate", "gap"])}


def narrow_furnish(world: World, params: Params) -> None:
    rng = world.rng
    length = float(world.window.s_near.max())
    variant = params["variant"]
    if variant == "corridor":
        a = rng.uniform(-2.0, length * 0.3)
        b = rng.uniform(length * 0.6, max(length - 1.0, length * 0.6 + 0.1))
        along = (world.s_near > a) & (world.s_near < b)
        for side in (-1, 1):
            o = rng.uniform(0.0, 0.5) + 0.4 * world_noise(world)
            if rng.random() < 0.3:
                o = o + rng.uniform(1.0, 3.0)
            beyond = (world.side == side) & along & (world.dist > o)
            if rng.random() < 0.6:
                world.occ |= beyond
            else:
                world.occ |= beyond & (world.dist <= o + 0.2 * rng.integers(1, 4))
                world.occ |= beyond & (world.dist > o + rng.uniform(2.0, 6.0))
    else:
        k = int(rng.integers(len(world.poses) // 3, max(len(world.poses) - 20, len(world.poses) // 3 + 1)))
        px, py, th = world.poses[k, :3]
        c, s = math.cos(th), math.sin(th)
        if variant == "gate":
            along = (world.X - px) * c + (world.Y - py) * s
            thick = 0.2 * rng.integers(1, 4)
            world.occ |= (np.abs(along - 1.3) < thick / 2 + 0.05)
        else:
            for side in (-1, 1):
                d = rng.uniform(3.0, 6.0)
                cx, cy = px + c * 1.3 - s * side * d, py + s * 1.3 + c * side * d
                if rng.random() < 0.5:
                    world.car(cx, cy, th + rng.normal(0, 0.2), push=(s * side, -c * side), tight=True,
                              big=rng.random() < 0.3)
                else:
                    world.place("rect", cx, cy, th + rng.normal(0, 0.3), rng.uniform(1.0, 5.0),
                                rng.uniform(0.5, 3.0), push=(s * side, -c * side), tight=True)
        # side walls or parked cars further away make it an alley or a street
        for side in (-1, 1):
            o = rng.uniform(0.5, 3.5)
            world.occ |= (world.side == side) & (world.dist > o) & (world.dist <= o + 0.4) & (rng.random() < 0.7)
    _scatter(world, int(rng.integers(0, 5)), near=0.2)


# ---------------------------------------------------------------- parking bay
def parking_path(rng: np.random.Generator, kappa0: float, rate: float, limit: float) -> tuple[CurvatureProfile, Params]:
    """Drive along an aisle and turn forward into a perpendicular or angled bay."""
    sigma = rng.choice([-1.0, 1.0])
    angle = math.radians(rng.uniform(84.0, 96.0) if rng.random() < 0.6 else rng.uniform(45.0, 70.0))
    p = CurvatureProfile(kappa0, rate, limit).ramp(0.0).hold(rng.uniform(0.5, 7.0))
    p.turn(sigma * angle - p.heading, rng.uniform(0.15, limit))
    p.hold(rng.uniform(1.0, 3.0))
    return p, {"sigma": sigma}


def parking_furnish(world: World, params: Params) -> None:
    rng = world.rng
    sigma = params["sigma"]
    gx, gy, gth = world.poses[-1, :3]
    veh_front, veh_rear, hw = 3.375, 0.67, 0.86
    c, s = math.cos(gth), math.sin(gth)
    sp = abs(s)  # sine of the bay angle to the aisle
    # rear and front of the parked car, in y' = sigma * y (the bay row lies at y' > 0)
    yg = sigma * gy
    rear = yg - veh_rear * sp - hw * abs(c)
    front = yg + veh_front * sp + hw * abs(c)
    entrance = rear - rng.uniform(0.0, 0.4)
    end = max(entrance + rng.uniform(4.6, 5.5) * sp, front + rng.uniform(0.2, 0.7))
    yp = sigma * world.Y
    behind = yp - end
    if rng.random() < 0.7:
        world.occ |= (behind > 0) & (behind < 0.2 * rng.integers(1, 3))
    world.occ |= behind > rng.uniform(0.5, 4.0)
    width = rng.uniform(2.3, 2.8)
    pitch = width / sp
    bx, by = gx + c * 1.35, gy + s * 1.35
    depth_axis = (c, s)
    for k in range(-9, 10):
        if k == 0:
            continue
        cx = bx + k * pitch
        if cx < XC[0] - 3 or cx > XC[-1] + 3:
            continue
        if rng.random() < (0.9 if abs(k) == 1 else 0.7):
            jitter = rng.normal(0, 0.25)
            x = cx + depth_axis[0] * jitter + rng.normal(0, 0.1)
            y = by + depth_axis[1] * jitter
            push = (-math.copysign(1.0, k), 0.0)
            world.car(x, y, gth + rng.normal(0, 0.04), push=push, tight=abs(k) == 1 and rng.random() < 0.7,
                      big=rng.random() < 0.08)
        elif rng.random() < 0.3:
            world.place("disc", cx - 0.5 * pitch + c * 0.5, by - 1.0 * s, length=rng.uniform(0.3, 0.6))
    aisle = rng.uniform(5.0, 7.5)
    opp = min(entrance - aisle, -1.4)
    if rng.random() < 0.85:
        ang = gth if rng.random() < 0.5 else -gth
        opitch = rng.uniform(2.3, 2.8) / max(abs(math.sin(ang)), 0.5)
        x = XC[0] + rng.uniform(0, opitch)
        while x < XC[-1] + 2:
            if rng.random() < 0.75:
                yc = sigma * (opp - 2.4)
                world.car(x, yc, ang + rng.normal(0, 0.04), push=(0.0, sigma), tight=rng.random() < 0.3)
            x += opitch
        world.occ |= (opp - 5.0 - yp) > rng.uniform(0.3, 3.0)
    _scatter(world, int(rng.integers(0, 3)), near=0.0)


# ---------------------------------------------------------------- lane change
def lane_change_path(rng: np.random.Generator, kappa0: float, rate: float, limit: float) -> tuple[CurvatureProfile, Params]:
    """Change lane around a car that blocks the lane ahead."""
    sigma = 1.0 if rng.random() < 0.7 else -1.0
    lane = rng.uniform(2.8, 3.6)
    target = lane * rng.uniform(0.9, 1.1)
    phi = math.radians(rng.uniform(10.0, 30.0))
    k = rng.uniform(0.08, limit)
    probe = CurvatureProfile(0.0, rate, limit).turn(phi, k).turn(-phi, k)
    shift = abs(integrate(probe, 0.05).poses[-1, 1])
    middle = max((target - shift) / math.sin(phi), 0.0)
    p = CurvatureProfile(kappa0, rate, limit).ramp(0.0).hold(rng.uniform(0.0, 5.0))
    p.turn(sigma * phi - p.heading, k).hold(middle)
    p.turn(-p.heading, k).hold(rng.uniform(0.5, 6.0))
    return p, {"sigma": sigma, "lane": lane}


def lane_change_furnish(world: World, params: Params) -> None:
    rng = world.rng
    sigma, lane = params["sigma"], params["lane"]
    shift = float(world.poses[-1, 1])
    park = rng.uniform(2.0, 2.4) if rng.random() < 0.5 else 0.0
    near_edge = -sigma * (lane / 2 + rng.uniform(0.1, 0.5) + park)
    far_edge = shift + sigma * (lane / 2 + rng.uniform(0.1, 0.5) + (lane if rng.random() < 0.3 else 0.0))
    right, left = (near_edge, far_edge) if sigma > 0 else (far_edge, near_edge)
    _road(world, 0.0, right, left, park if sigma > 0 else 0.0, 0.0 if sigma > 0 else park)
    # the blocking car stands in the old lane just beyond where the swept footprint leaves it
    lane_y = rng.normal(0, 0.2)
    win = world.window  # decided on the window, so that every canvas draws the same blocker
    in_lane = win.forbidden & (np.abs(win.Y - lane_y) < 0.9)
    x_free = float(win.X[in_lane].max()) if in_lane.any() else float(world.poses[-1, 0])
    big = rng.random() < 0.35
    half = 3.2 if big else 2.3
    blocker_x = x_free + half + rng.uniform(0.0, 1.5)
    world.car(blocker_x, lane_y, rng.normal(0, 0.04), push=(-1.0, 0.0), tight=rng.random() < 0.7, big=big)
    if rng.random() < 0.5:
        world.car(blocker_x + rng.uniform(6.0, 9.0), rng.normal(0, 0.3), 0.0, big=rng.random() < 0.3)
    _scatter(world, int(rng.integers(0, 3)), near=0.0)


# ---------------------------------------------------------------- open area
def open_area_path(rng: np.random.Generator, kappa0: float, rate: float, limit: float) -> tuple[CurvatureProfile, Params]:
    """Wind through an open yard or parking lot with scattered obstacles."""
    p = CurvatureProfile(kappa0, rate, limit)
    for _ in range(int(rng.integers(1, 4))):
        k = 0.0 if rng.random() < 0.25 else rng.uniform(-limit, limit)
        p.ramp(k).hold(rng.uniform(1.0, 7.0))
    p.ramp(0.0 if rng.random() < 0.5 else p.kappa * 0.5).hold(rng.uniform(0.5, 4.0))
    return p, {}


def _scatter(world: World, count: int, near: float) -> None:
    """``count`` objects: cars, pillars, boxes, wall pieces; a fraction ``near`` next to the path."""
    rng = world.rng
    poses = world.poses
    for _ in range(count):
        kind = rng.random()
        if rng.random() < near:
            k = int(rng.integers(0, len(poses)))
            px, py, th = poses[k, :3]
            side = rng.choice([-1.0, 1.0])
            d = rng.uniform(2.0, 5.0)
            along = rng.uniform(-0.5, 3.0)
            cx = px + math.cos(th) * along - math.sin(th) * side * d
            cy = py + math.sin(th) * along + math.cos(th) * side * d
            push = (math.sin(th) * side, -math.cos(th) * side)
            tight = rng.random() < 0.6
        else:
            cx, cy = rng.uniform(XC[0], XC[-1]), rng.uniform(-12.5, 12.5)
            push, tight = None, False
        heading = rng.uniform(-math.pi, math.pi)
        if kind < 0.4:
            world.car(cx, cy, heading, push=push, tight=tight, big=rng.random() < 0.15)
        elif kind < 0.6:
            world.place("disc", cx, cy, length=rng.uniform(0.3, 1.2), push=push, tight=tight)
        elif kind < 0.8:
            world.place("rect", cx, cy, heading, rng.uniform(0.6, 3.0), rng.uniform(0.6, 2.0), push=push, tight=tight)
        else:
            world.place("rect", cx, cy, heading, rng.uniform(2.0, 9.0), rng.uniform(0.2, 0.5), push=push, tight=tight)


def open_area_furnish(world: World, params: Params) -> None:
    rng = world.rng
    _scatter(world, int(rng.integers(6, 22)), near=0.45)
    if rng.random() < 0.6:
        o = rng.uniform(3.0, 8.0)
        world.occ |= (world.dist > o) & (world_noise(world) > rng.uniform(0.4, 0.7))


#: name -> (path builder, world builder), in the fixed order that defines category indices.
CATEGORY_BUILDERS: dict[str, tuple[Callable[..., tuple[CurvatureProfile, Params]], Callable[[World, Params], None]]] = {
    "curved_road": (curved_road_path, curved_road_furnish),
    "intersection": (intersection_path, intersection_furnish),
    "narrow_passage": (narrow_path, narrow_furnish),
    "parking": (parking_path, parking_furnish),
    "lane_change": (lane_change_path, lane_change_furnish),
    "open_area": (open_area_path, open_area_furnish),
}
