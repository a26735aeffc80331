"""Maneuvers at the vehicle's limits: four more path-first families and a ``tight`` variant of every category.

The families follow the six of :mod:`.categories`: a path builder
``path(rng, kappa0, rate, limit) -> (CurvatureProfile, params)`` (``limit`` is
``CURVATURE_FRACTION * kappa_max``) and a world builder ``furnish(world, params)``:

- ``u_turn``: a heading change of 120-180 deg with the curvature held at 0.85-0.95 kappa_max, on a
  hairpin bend (inner island, outer wall), at the end of a dead-end road, or in a fenced turn-around area;
- ``side_street``: an 80-100 deg turn at 0.8-0.95 kappa_max into a street 2.2-3.0 m wide between
  building walls, whose corners come as close to the swept footprint as the clearance allows;
- ``bay_entry``: forward entry into a perpendicular bay (from an aisle at an angle to the start: a
  heading change of 50-85 deg) or an angled one (45-70 deg to an aisle along the start's heading),
  whose neighbours (parked cars or walls) stand 0.15-0.3 m (exactly, :data:`BAY_GAP`) from the parked
  car on each side;
- ``chicane``: an S of two or three lobes of alternating sign, the sharpest at 0.8-0.95 kappa_max,
  with an obstacle on the inside of every lobe (which a straighter path would hit) and walls outside.

``<category>_tight`` (for all ten) keeps the category's path and world, draws a small clearance
(:data:`TIGHT_CLEARANCE`) and lines both sides of the path with walls, kerbs, posts or parked cars
that hug its swept footprint along most of its length (:func:`hug`): obstacles come within about
0.1-0.3 m of the footprint along most of the path, not at one spot.

Some families fix their own clearance from their path's parameters (``params["clearance"]``, see
:data:`CLEARANCE_RULES`); the six original categories keep the generator's draw, so their scenarios are
unchanged.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

from .checks import footprint_clearance
from .categories import CATEGORY_BUILDERS, Params, _intervals, _in_intervals, _scatter, furnish_roadside, world_noise
from .paths import CURVATURE_FRACTION, CurvatureProfile
from .scenario import CATEGORIES, FAMILIES, TIGHT_SUFFIX
from .world import XC, World

#: Clearance [m] range kept from the swept footprint in the tight variants (before the sweep margin and
#: the cell size, which add about 0.05-0.2 m to the exact clearance).
TIGHT_CLEARANCE = (0.06, 0.16)
#: Fraction of the path's length that the tight variants' hugging obstacles line on each side (range).
TIGHT_COVER = (0.8, 0.95)


def _kmax(limit: float) -> float:
    """The vehicle's curvature limit [1/m] from the builders' ``limit``."""
    return limit / CURVATURE_FRACTION


def _frame(world: World, x0: float, y0: float, th: float) -> tuple[np.ndarray, np.ndarray]:
    """Along and left coordinates [m] of the canvas's cell centres in the frame at local pose ``(x0, y0, th)``."""
    c, s = math.cos(th), math.sin(th)
    dx, dy = world.X - x0, world.Y - y0
    return c * dx + s * dy, c * dy - s * dx


def _forbidden_extent(world: World, values: np.ndarray, select: np.ndarray | None = None) -> tuple[float, float]:
    """Smallest and largest of ``values`` (window cells) over the window's forbidden cells (in ``select``)."""
    mask = world.forbidden if select is None else world.forbidden & select
    if not mask.any():
        return math.inf, -math.inf
    v = values[mask]
    return float(v.min()), float(v.max())


def _lobes(world: World, threshold: float) -> list[tuple[int, float]]:
    """``(pose index, sign)`` of the curvature peak of every run of the path where ``|kappa| > threshold``."""
    k = world.poses[:, 3]
    out = []
    i = 0
    while i < len(k):
        if abs(k[i]) > threshold:
            j = i
            while j < len(k) and abs(k[j]) > threshold and np.sign(k[j]) == np.sign(k[i]):
                j += 1
            peak = i + int(np.argmax(np.abs(k[i:j])))
            out.append((peak, float(np.sign(k[i]))))
            i = j
        else:
            i += 1
    return out


def _side_walls(world: World, offsets: tuple[float, float], solid_beyond: tuple[float, float] | None = None) -> None:
    """A wall band (0.2-0.4 m) at distance ``offsets[side]`` beyond the forbidden set on each side of the
    path, optionally solid from ``solid_beyond[side]`` on (right = index 0, left = index 1)."""
    rng = world.rng
    noise = world_noise(world)
    for k, side in enumerate((-1, 1)):
        o = offsets[k] + 0.3 * noise
        beyond = (world.side == side) & (world.dist > o)
        world.occ |= beyond & (world.dist <= o + 0.2 * rng.integers(1, 3))
        if solid_beyond is not None:
            world.occ |= beyond & (world.dist > o + solid_beyond[k])


def _approach_and_turn(rng: np.random.Generator, kappa0: float, rate: float, limit: float,
                       degrees: tuple[float, float], fraction: tuple[float, float]) -> tuple[CurvatureProfile, float]:
    """A straight approach of 0.5-6 m, then a turn of ``degrees`` (uniform, left or right) held at a
    ``fraction`` (uniform) of kappa_max: the profile and the turn's sign."""
    sigma = 1.0 if rng.random() < 0.5 else -1.0
    delta = sigma * math.radians(rng.uniform(*degrees))
    k = min(_kmax(limit) * rng.uniform(*fraction), limit)
    p = CurvatureProfile(kappa0, rate, limit).ramp(0.0).hold(rng.uniform(0.5, 6.0))
    p.turn(delta - p.heading, k)
    return p, sigma


# ---------------------------------------------------------------- u-turn
def u_turn_path(rng: np.random.Generator, kappa0: float, rate: float, limit: float) -> tuple[CurvatureProfile, Params]:
    """Turn around: 120-180 deg at 0.85-0.95 kappa_max after a short approach."""
    p, sigma = _approach_and_turn(rng, kappa0, rate, limit, (120.0, 180.0), (0.85, 0.95))
    p.hold(rng.uniform(0.0, 2.5))
    u = rng.random()
    variant = "hairpin" if u < 0.4 else ("dead_end" if u < 0.75 else "turnaround")
    return p, {"sigma": sigma, "variant": variant}


def u_turn_furnish(world: World, params: Params) -> None:
    rng = world.rng
    variant = params["variant"]
    if variant == "hairpin":
        # a mountain road: the inner side an island of rock or buildings, the outer side a wall or barrier
        o_in, o_out = rng.uniform(0.0, 0.8), rng.uniform(0.0, 1.2)
        sigma = params["sigma"]
        inner, outer = (1, 0) if sigma > 0 else (0, 1)
        offsets = [0.0, 0.0]
        offsets[inner], offsets[outer] = o_in, o_out
        beyond = [0.0, 0.0]
        beyond[inner], beyond[outer] = rng.uniform(0.2, 1.0), rng.uniform(1.5, 6.0)
        _side_walls(world, (offsets[0], offsets[1]), (beyond[0], beyond[1]))
        _scatter(world, int(rng.integers(0, 3)), near=0.5)
        return
    win = world.window
    lo_y, hi_y = _forbidden_extent(win, win.Y)
    _, hi_x = _forbidden_extent(win, win.X)
    if variant == "dead_end":
        # a road along x wide enough to turn in, ending in a wall or a building
        right = lo_y - rng.uniform(0.0, 0.6)
        left = hi_y + rng.uniform(0.0, 0.6)
        end = hi_x + rng.uniform(0.0, 0.8)
        span = (-6.0, end)
        furnish_roadside(world, world.Y, world.X, right, -1, 0.0, 0.0, span)
        furnish_roadside(world, world.Y, world.X, left, +1, 0.0, 0.0, span)
        beyond = world.X - end
        world.occ |= (beyond > 0) & (beyond <= 0.2 * rng.integers(1, 3))
        world.occ |= beyond > rng.uniform(0.3, 3.0) + 0.8 * world_noise(world)
        _scatter(world, int(rng.integers(0, 3)), near=0.3)
        return
    # a turn-around area: a paved patch fenced around the swept path, the access road behind the start
    o = rng.uniform(0.2, 2.0)
    fence = (world.dist > o + 0.5 * world_noise(world)) & (world.X > rng.uniform(-1.0, 2.0))
    world.occ |= fence & (world.dist <= o + 0.2 * rng.integers(1, 3) + 0.5) & (rng.random() < 0.85)
    world.occ |= fence & (world.dist > o + rng.uniform(1.0, 5.0))
    _scatter(world, int(rng.integers(2, 7)), near=0.6)


# ---------------------------------------------------------------- side street
def side_street_path(rng: np.random.Generator, kappa0: float, rate: float, limit: float) -> tuple[CurvatureProfile, Params]:
    """Turn 80-100 deg at 0.8-0.95 kappa_max into a street 2.2-3.0 m wide."""
    p, sigma = _approach_and_turn(rng, kappa0, rate, limit, (80.0, 100.0), (0.8, 0.95))
    p.hold(rng.uniform(1.5, 3.5))
    width = rng.uniform(2.2, 3.0)
    slack = (width - 1.72) / 2  # the default car's half width is 0.86 m
    clearance = rng.uniform(0.02, max(0.03, min(0.25, slack - 0.15)))
    return p, {"sigma": sigma, "width": width, "clearance": clearance}


def side_street_furnish(world: World, params: Params) -> None:
    rng = world.rng
    sigma, width = params["sigma"], params["width"]
    gx, gy, gth = world.poses[-1, :3]
    win = world.window
    # street frame: u along the side street, v to its left; the goal lies on its centre line
    _, v_win = _frame(win, gx, gy, gth)
    _, v = _frame(world, gx, gy, gth)
    yw = sigma * win.Y
    yp = sigma * world.Y
    # the main road's near edge (on the street's side) just clears the sweep on each side of the street
    inner_v = v_win * sigma > width / 2  # the block on the inside of the turn (toward the start)
    outer_v = v_win * sigma < -width / 2
    _, in_top = _forbidden_extent(win, yw, inner_v)
    _, out_top = _forbidden_extent(win, yw, outer_v)
    edge_in = max(in_top, 0.9) + rng.uniform(0.05, 0.4)
    # the outer corner starts at the latest 1 m before the goal; where the car's front still swings
    # over it, the corner is cut along the swept footprint (a chamfered kerb)
    edge_out = max(edge_in, min(max(out_top, 0.9) + rng.uniform(0.05, 0.4), sigma * gy - 1.0))
    half = width / 2
    block_in = (sigma * v > half) & (yp > edge_in)
    block_out = (sigma * v < -half) & (yp > edge_out)
    walls = block_in | block_out
    world.occ |= walls & (rng.random() < 0.95)
    # the far side of the main road: a kerb, a sidewalk and building fronts
    lo, _ = _forbidden_extent(win, yw)
    far = lo - rng.uniform(0.2, 3.0)
    beyond = far - yp
    world.occ |= (beyond > 0) & (beyond <= 0.2 * rng.integers(1, 3))
    fronts = _in_intervals(world.X, _intervals(rng, XC[0] - 2, XC[-1] + 2, 10.0, 3.0))
    world.occ |= (beyond > rng.uniform(1.5, 4.0) + 0.8 * world_noise(world)) & fronts
    # parked cars along the far kerb, a bin or a bollard in the side street
    if rng.random() < 0.5:
        t = XC[0] + rng.uniform(-2.0, 2.0)
        while t < XC[-1] + 2:
            length = rng.uniform(4.0, 4.9)
            if rng.random() < 0.7:
                world.car(t + length / 2, sigma * (far + 1.0), 0.0, push=(0.0, sigma), tight=rng.random() < 0.5)
            t += length + rng.uniform(0.6, 4.0)
    for _ in range(int(rng.integers(0, 3))):
        u = rng.uniform(2.0, 10.0)
        lat = rng.choice([-1.0, 1.0]) * (half - 0.3)
        c, s = math.cos(gth), math.sin(gth)
        world.place("disc", gx + c * u - s * lat, gy + s * u + c * lat, length=rng.uniform(0.3, 0.6))
    _scatter(world, int(rng.integers(0, 3)), near=0.0)


# ---------------------------------------------------------------- bay entry
#: Gap [m] between the parked car and each neighbour of its bay.
BAY_GAP = (0.15, 0.3)


def bay_entry_path(rng: np.random.Generator, kappa0: float, rate: float, limit: float) -> tuple[CurvatureProfile, Params]:
    """Turn forward into a bay and drive straight into it for the last 3.5-5.2 m (a bay 0.3-0.6 m wider than
    the car takes a car that is straight before its front passes the neighbours).

    Perpendicular bays (60 %): the aisle runs at right angles to the bay, and the car starts at an angle to
    it (the heading change is 50-85 deg; a straight entry from along the aisle would not end in the window).
    Angled bays: the aisle runs along the start's heading, the bay at 45-70 deg to it."""
    sigma = 1.0 if rng.random() < 0.5 else -1.0
    perpendicular = rng.random() < 0.6
    angle = math.radians(rng.uniform(50.0, 85.0) if perpendicular else rng.uniform(45.0, 70.0))
    k = min(_kmax(limit) * rng.uniform(0.75, 0.95), limit)
    p = CurvatureProfile(kappa0, rate, limit).ramp(0.0).hold(rng.uniform(0.5, 4.0))
    p.turn(sigma * angle - p.heading, k)
    p.hold(rng.uniform(4.4, 5.2) if perpendicular else rng.uniform(3.5, 5.0))
    aisle = sigma * (angle - math.radians(rng.uniform(88.0, 92.0))) if perpendicular else 0.0
    gaps = (rng.uniform(*BAY_GAP), rng.uniform(*BAY_GAP))
    # the clearance keeps the sensor artefacts (ragged edges, speckle) about as far as the neighbours
    return p, {"sigma": sigma, "aisle": aisle, "gaps": gaps, "clearance": max(0.02, min(gaps) - 0.06)}


def _neighbour(world: World, x: float, y: float, th: float, lateral: tuple[float, float], length: float,
               width: float, gap: float, hollow: bool) -> float:
    """Place a bay's neighbour (a rectangle of ``length`` x ``width`` centred at ``(x, y)``, heading ``th``)
    at the first offset along ``lateral`` (2 cm steps, up to 1.5 m) where it keeps clear of the forbidden
    set and its cells lie at least ``gap`` [m] (exactly, as cell squares) from the parked car's footprint.
    Decided on the window; returns the offset used (inf if none)."""
    win = world.window
    goal = win.poses[-1:, :3]
    for step in range(76):
        t = 0.02 * step
        cx, cy = x + lateral[0] * t, y + lateral[1] * t
        cells = win.rect_cells(cx, cy, th, length, width)
        if cells[0].size == 0:
            return math.inf
        if win._gap(cells) <= 0:
            continue
        centres = np.stack([win.X[cells], win.Y[cells]], -1)
        if footprint_clearance(goal, centres, win.canvas.resolution / 2, world.vehicle, 1.0)[0] >= gap:
            world.place("rect", cx, cy, th, length, width, hollow=hollow)
            return t
    return math.inf


def bay_entry_furnish(world: World, params: Params) -> None:
    rng = world.rng
    sigma, aisle = params["sigma"], params["aisle"]
    veh = world.vehicle
    gx, gy, gth = world.poses[-1, :3]
    c, s = math.cos(gth), math.sin(gth)
    ad = (math.cos(aisle), math.sin(aisle))  # along the aisle (and the row of bays)
    sb = max(abs(math.sin(gth - aisle)), 0.5)  # the bay's angle to the aisle
    mid = (veh.front - veh.rear) / 2
    bx, by = gx + c * mid, gy + s * mid  # the parked car's centre
    hw = veh.width / 2
    # the two neighbours, each at its own gap, then further cars of the row
    for k, side in enumerate((-1.0, 1.0)):
        wall = rng.random() < 0.25
        if wall:
            length, width = veh.length + rng.uniform(0.5, 1.5), rng.uniform(0.2, 0.4)
        else:
            length, width = rng.uniform(3.9, 4.9), rng.uniform(1.7, 1.95)
        along = rng.normal(0.0, 0.2) + (length - veh.length) / 2 * (1.0 if wall else rng.uniform(-1.0, 1.0))
        gap = params["gaps"][k]
        off = (hw + gap + width / 2 - 0.15) / sb
        x = bx + c * along + side * ad[0] * off
        y = by + s * along + side * ad[1] * off
        _neighbour(world, x, y, gth + rng.normal(0, 0.01), (side * ad[0], side * ad[1]), length, width, gap,
                   not wall and rng.random() < 0.15)
    pitch = rng.uniform(2.35, 2.8)
    for k in (-4, -3, -2, 2, 3, 4):
        if rng.random() < 0.75:
            off = math.copysign((hw + 0.25 + 0.95 + (abs(k) - 1) * pitch) / sb, k)
            x, y = bx + ad[0] * off + c * rng.normal(0, 0.2), by + ad[1] * off + s * rng.normal(0, 0.2)
            world.car(x, y, gth + rng.normal(0, 0.04), push=(-math.copysign(ad[0], k), -math.copysign(ad[1], k)))
    # across the aisle (q > 0 toward the row): the row's back, the aisle's far side and the opposite row
    def across(w: World) -> np.ndarray:
        return sigma * (w.Y * ad[0] - w.X * ad[1])

    q = across(world)
    corners = veh.corners(np.array([gx, gy, gth]))
    q_front = float(np.max(sigma * (corners[:, 1] * ad[0] - corners[:, 0] * ad[1])))
    back = q_front + rng.uniform(0.2, 0.7)
    if rng.random() < 0.7:
        world.occ |= (q > back) & (q <= back + 0.2 * rng.integers(1, 3))
    world.occ |= q > back + rng.uniform(0.5, 4.0)
    win = world.window
    lo, _ = _forbidden_extent(win, across(win))
    opp = lo - rng.uniform(0.3, 2.5)
    if rng.random() < 0.8:
        head = aisle + sigma * math.pi / 2 * (1.0 if rng.random() < 0.5 else -1.0)
        t = -26.0 + rng.uniform(0, 2.6)
        n = (ad[1] * sigma, -ad[0] * sigma)  # across the aisle, away from the row
        while t < 26.0:
            if rng.random() < 0.75:
                x = ad[0] * t + n[0] * (2.4 - opp)
                y = ad[1] * t + n[1] * (2.4 - opp)
                if XC[0] - 3 < x < XC[-1] + 3 and abs(y) < 16:
                    world.car(x, y, head + rng.normal(0, 0.04), push=(-n[0], -n[1]), tight=rng.random() < 0.4)
            t += rng.uniform(2.4, 2.9)
    world.occ |= (opp - 5.0 - q) > rng.uniform(0.3, 3.0)
    _scatter(world, int(rng.integers(0, 2)), near=0.0)


# ---------------------------------------------------------------- chicane
def chicane_path(rng: np.random.Generator, kappa0: float, rate: float, limit: float) -> tuple[CurvatureProfile, Params]:
    """An S of two or three lobes of alternating sign; the sharpest at 0.8-0.95 kappa_max."""
    kmax = _kmax(limit)
    sigma = 1.0 if rng.random() < 0.5 else -1.0
    lobes = 2 if rng.random() < 0.5 else 3
    phi = math.radians(rng.uniform(25.0, 60.0) if lobes == 2 else rng.uniform(20.0, 40.0))
    ks = [min(kmax * rng.uniform(0.6, 0.95), limit) for _ in range(lobes)]
    ks[int(rng.integers(0, lobes))] = min(kmax * rng.uniform(0.8, 0.95), limit)
    headings = [sigma * phi, 0.0] if lobes == 2 else [sigma * phi, -sigma * phi, 0.0]
    p = CurvatureProfile(kappa0, rate, limit).ramp(0.0).hold(rng.uniform(0.5, 4.0))
    for i, (target, k) in enumerate(zip(headings, ks)):
        p.turn(target - p.heading, k)
        if i < lobes - 1:
            p.hold(rng.uniform(0.0, 2.0))
    p.hold(rng.uniform(0.5, 4.0))
    return p, {"lobes": lobes}


def inside_lobes(world: World) -> None:
    """An obstacle on the inside of every lobe of the path (every run where ``|kappa| > 0.3 kappa_max``,
    where a straighter path would run), pushed up to the swept footprint: a parked car, a block, or a row
    of posts."""
    rng = world.rng
    poses = world.poses
    kmax = world.vehicle.kappa_max
    for k, sign in _lobes(world, 0.3 * kmax):
        px, py, th = poses[k, :3]
        d = rng.uniform(2.5, 4.0)
        cx, cy = px - math.sin(th) * sign * d, py + math.cos(th) * sign * d
        push = (math.sin(th) * sign, -math.cos(th) * sign)
        kind = rng.random()
        if kind < 0.4:
            world.car(cx, cy, th + rng.normal(0, 0.2), push=push, tight=True, big=rng.random() < 0.2)
        elif kind < 0.75:
            world.place("rect", cx, cy, th + rng.normal(0, 0.3), rng.uniform(1.0, 3.5), rng.uniform(0.3, 1.5),
                        push=push, tight=True)
        else:
            for j in range(int(rng.integers(2, 5))):
                a = rng.uniform(-1.5, 1.5)
                world.place("disc", cx + math.cos(th) * a, cy + math.sin(th) * a, length=rng.uniform(0.3, 0.5),
                            push=push, tight=True)


def chicane_furnish(world: World, params: Params) -> None:
    rng = world.rng
    inside_lobes(world)
    # the road's edges outside the lobes
    if rng.random() < 0.8:
        _side_walls(world, (rng.uniform(0.3, 2.0), rng.uniform(0.3, 2.0)),
                    (rng.uniform(1.0, 5.0), rng.uniform(1.0, 5.0)) if rng.random() < 0.6 else None)
    _scatter(world, int(rng.integers(0, 4)), near=0.3)


# ---------------------------------------------------------------- tight variants
def hug(world: World) -> None:
    """Line both sides of the path with obstacles that hug its swept footprint (just outside the forbidden
    set) along most of its length: a wall or kerb band, a row of posts, or parked cars, with short gaps."""
    rng = world.rng
    poses = world.poses
    length = float(world.window.s_near.max())
    inner = (world.s_near > 0.05) & (world.s_near < length - 0.05)
    for side in (-1, 1):
        cover = rng.uniform(*TIGHT_COVER)
        n_gaps = int(rng.integers(0, 3))
        gap_total = (1.0 - cover) * length
        cuts = np.sort(rng.uniform(0.0, length, n_gaps))
        widths = rng.dirichlet(np.ones(n_gaps)) * gap_total if n_gaps else np.zeros(0)
        spans, t = [], 0.0
        for cut, w in zip(cuts, widths):
            a = max(cut - w / 2, t)
            spans.append((t, a))
            t = min(a + w, length)
        spans.append((t, length + 1.0))
        style = rng.random()
        if style < 0.55:
            thick = 0.2 * rng.integers(1, 4)
            band = (world.side == side) & inner & (world.dist > 0) & (world.dist <= thick)
            world.occ |= band & _in_intervals(world.s_near, spans)
            if rng.random() < 0.5:
                world.occ |= (world.side == side) & inner & (world.dist > rng.uniform(1.0, 4.0))
            continue
        solid_cars = style >= 0.8
        s_path = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(poses[:, 0]), np.diff(poses[:, 1])))])
        for a, b in spans:
            t = a + rng.uniform(0.0, 0.5)
            while t < min(b, length):
                k = int(np.searchsorted(s_path, t))
                k = min(k, len(poses) - 1)
                px, py, th = poses[k, :3]
                push = (math.sin(th) * side, -math.cos(th) * side)
                d = rng.uniform(1.5, 3.0)
                cx, cy = px - math.sin(th) * side * d, py + math.cos(th) * side * d
                if solid_cars:
                    length_car = rng.uniform(3.9, 4.9)
                    world.car(cx + math.cos(th) * length_car / 2, cy + math.sin(th) * length_car / 2, th,
                              push=push, tight=True)
                    t += length_car + rng.uniform(0.3, 1.5)
                else:
                    world.place("disc", cx, cy, length=rng.uniform(0.2, 0.5), push=push, tight=True)
                    t += rng.uniform(0.8, 2.5)


def _tight_furnish(base: Callable[[World, Params], None]) -> Callable[[World, Params], None]:
    def furnish(world: World, params: Params) -> None:
        base(world, params)
        hug(world)

    furnish.__doc__ = f"{base.__name__}, then obstacles hugging the path (:func:`hug`)."
    return furnish


def _tight_clearance(rng: np.random.Generator, params: Params) -> float:
    """The tight variants' clearance [m]: :data:`TIGHT_CLEARANCE`, or the family's own if it is smaller."""
    c = float(rng.uniform(*TIGHT_CLEARANCE))
    return min(c, float(params["clearance"])) if "clearance" in params else c


def _own_clearance(rng: np.random.Generator, params: Params) -> float:
    return float(params["clearance"])


_FAMILY_BUILDERS = {
    "u_turn": (u_turn_path, u_turn_furnish),
    "side_street": (side_street_path, side_street_furnish),
    "bay_entry": (bay_entry_path, bay_entry_furnish),
    "chicane": (chicane_path, chicane_furnish),
}

#: Every generated category: name -> (path builder, world builder). The six originals, the four
#: families, then ``<name>_tight`` for each of the ten.
BUILDERS: dict[str, tuple[Callable[..., tuple[CurvatureProfile, Params]], Callable[[World, Params], None]]] = {
    **CATEGORY_BUILDERS, **_FAMILY_BUILDERS}
for _name in CATEGORIES + FAMILIES:
    _path, _furnish = BUILDERS[_name]
    BUILDERS[_name + TIGHT_SUFFIX] = (_path, _tight_furnish(_furnish))

#: Categories whose clearance [m] is not the generator's usual draw: name -> rule(rng, params).
CLEARANCE_RULES: dict[str, Callable[[np.random.Generator, Params], float]] = {
    "side_street": _own_clearance,
    "bay_entry": _own_clearance,
    **{name + TIGHT_SUFFIX: _tight_clearance for name in CATEGORIES + FAMILIES},
}
