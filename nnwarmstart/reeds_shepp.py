"""Reeds-Shepp curves: the shortest paths of a car that drives forward and in reverse (docs/design.md §15).

What it does
    A Reeds-Shepp path joins two poses with at most five pieces, each an arc of radius ``rho`` turning
    left (``L``) or right (``R``) or a straight (``S``), each driven forward (positive length) or in
    reverse (negative length). Reeds and Shepp showed that the shortest such path is one of 48 words in
    five families: CSC, CCC, CCCC, CCSC (and its mirror CSCC), CCSCC. :func:`rs_paths` returns every word
    that exists between two poses (cheapest first under optional reverse and cusp costs),
    :func:`rs_shortest` the shortest, :func:`rs_distance` only its length (for many start poses). Plain
    floats, not numpy: the search asks for one pose at a time (about 0.1 ms per pair).

How
    The goal is expressed in the start's frame and scaled by ``1 / rho``. Each family has one or two
    closed-form base solutions; the other words of the family come from the three symmetries of the
    problem: time flip (``(x, y, phi) -> (-x, y, -phi)``, all lengths negated), reflection (``(x, y,
    phi) -> (x, -y, -phi)``, ``L`` and ``R`` swapped), both, and for the families that are not their
    own reverse the backwards path (goal and start exchanged, pieces in reverse order). Every candidate
    is verified by driving it (closed-form arc integration) and dropped unless it lands on the goal
    within ``1e-6 rho``, so a candidate returned is a correct path. ``rs_distance`` agrees with OMPL's
    ``ReedsSheppStateSpace.distance`` (``tests/test_reeds_shepp.py``).

Conventions
    A piece's curvature ``kappa`` is the steering curvature (``+1 / rho`` for ``L`` whichever the
    direction), so the heading changes by ``kappa * signed length``. :func:`sample_pieces` samples pieces
    densely in driving order with a direction column (+1 forward, -1 reverse).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import InputError, check_finite_scalar

_PI = math.pi
_HALF_PI = 0.5 * math.pi
_TWO_PI = 2.0 * math.pi
_VERIFY_TOL = 1e-6  # [rho] how close a driven candidate must land on the goal
_EPS = 1e-10


@dataclass(frozen=True)
class RSPath:
    """A Reeds-Shepp path: piece ``types`` (``"L"``, ``"S"``, ``"R"``) and signed ``lengths`` [m] (negative:
    reverse), zero-length pieces removed; ``length`` [m] is the total distance driven; ``rho`` [m] the
    turning radius."""

    types: tuple[str, ...]
    lengths: tuple[float, ...]
    rho: float

    @property
    def length(self) -> float:
        return float(sum(abs(v) for v in self.lengths))

    @property
    def cusps(self) -> int:
        """Number of direction changes."""
        signs = [math.copysign(1.0, v) for v in self.lengths]
        return sum(1 for a, b in zip(signs[:-1], signs[1:]) if a != b)

    @property
    def reverse_length(self) -> float:
        """Distance driven in reverse [m]."""
        return float(sum(-v for v in self.lengths if v < 0))

    def pieces(self, start: tuple[float, float, float]) -> list[tuple[float, float, float, float, float]]:
        """Pieces ``(x, y, theta, kappa, signed length)`` from ``start`` (x, y, theta) in driving order."""
        out = []
        x, y, th = (float(v) for v in start)
        for t, length in zip(self.types, self.lengths):
            k = {"L": 1.0, "R": -1.0, "S": 0.0}[t] / self.rho
            out.append((x, y, th, k, float(length)))
            x, y, th = _drive(x, y, th, k, float(length))
        return out


def _drive(x: float, y: float, th: float, k: float, s: float) -> tuple[float, float, float]:
    """Pose after signed arc length ``s`` with steering curvature ``k``."""
    if abs(k * s) < 1e-12:
        return x + s * math.cos(th), y + s * math.sin(th), th
    th1 = th + k * s
    return x + (math.sin(th1) - math.sin(th)) / k, y + (math.cos(th) - math.cos(th1)) / k, th1


def _mod2pi(a: float) -> float:
    return (a + _PI) % _TWO_PI - _PI


def _tau_omega(u: float, v: float, xi: float, eta: float, phi: float) -> tuple[float, float]:
    delta = _mod2pi(u - v)
    a = math.sin(u) - math.sin(delta)
    b = math.cos(u) - math.cos(delta) - 1.0
    t1 = math.atan2(eta * a - xi * b, xi * a + eta * b)
    t2 = 2.0 * (math.cos(delta) - math.cos(v) - math.cos(u)) + 3.0
    tau = _mod2pi(t1 + _PI) if t2 < 0 else _mod2pi(t1)
    return tau, _mod2pi(tau - u + v - phi)


# Base solutions in plain floats (the search calls them for one pose at a time, where numpy's per-call
# overhead would dominate): goal (x, y, phi) in the start frame scaled by 1 / rho -> signed lengths or None.
Lengths = tuple[float, ...]


def _lsl(x: float, y: float, phi: float) -> Lengths | None:
    xi, eta = x - math.sin(phi), y - 1.0 + math.cos(phi)
    u, t = math.hypot(xi, eta), math.atan2(eta, xi)
    v = _mod2pi(phi - t)
    return (t, u, v) if t >= -_EPS and v >= -_EPS else None


def _lsr(x: float, y: float, phi: float) -> Lengths | None:
    xi, eta = x + math.sin(phi), y - 1.0 - math.cos(phi)
    sq = xi * xi + eta * eta
    if sq < 4.0:
        return None
    u = math.sqrt(sq - 4.0)
    t = _mod2pi(math.atan2(eta, xi) + math.atan2(2.0, u))
    v = _mod2pi(t - phi)
    return (t, u, v) if t >= -_EPS and v >= -_EPS else None


def _lrl(x: float, y: float, phi: float) -> Lengths | None:
    xi, eta = x - math.sin(phi), y - 1.0 + math.cos(phi)
    u1 = math.hypot(xi, eta)
    if u1 > 4.0:
        return None
    u = -2.0 * math.asin(0.25 * u1)
    t = _mod2pi(math.atan2(eta, xi) + 0.5 * u + _PI)
    v = _mod2pi(phi - t + u)
    return (t, u, v) if t >= -_EPS and u <= _EPS else None


def _lrlr_a(x: float, y: float, phi: float) -> Lengths | None:
    xi, eta = x + math.sin(phi), y - 1.0 - math.cos(phi)
    rho = 0.25 * (2.0 + math.hypot(xi, eta))
    if rho > 1.0:
        return None
    u = math.acos(rho)
    t, v = _tau_omega(u, -u, xi, eta, phi)
    return (t, u, -u, v) if t >= -_EPS and v <= _EPS else None


def _lrlr_b(x: float, y: float, phi: float) -> Lengths | None:
    xi, eta = x + math.sin(phi), y - 1.0 - math.cos(phi)
    rho = (20.0 - xi * xi - eta * eta) / 16.0
    if not 0.0 <= rho <= 1.0:
        return None
    u = -math.acos(rho)
    if u < -_HALF_PI:
        return None
    t, v = _tau_omega(u, u, xi, eta, phi)
    return (t, u, u, v) if t >= -_EPS and v >= -_EPS else None


def _lrsl(x: float, y: float, phi: float) -> Lengths | None:
    xi, eta = x - math.sin(phi), y - 1.0 + math.cos(phi)
    rho = math.hypot(xi, eta)
    if rho < 2.0:
        return None
    r = math.sqrt(rho * rho - 4.0)
    u = 2.0 - r
    t = _mod2pi(math.atan2(eta, xi) + math.atan2(r, -2.0))
    v = _mod2pi(phi - _HALF_PI - t)
    return (t, -_HALF_PI, u, v) if t >= -_EPS and u <= _EPS and v <= _EPS else None


def _lrsr(x: float, y: float, phi: float) -> Lengths | None:
    xi, eta = x + math.sin(phi), y - 1.0 - math.cos(phi)
    rho = math.hypot(-eta, xi)
    if rho < 2.0:
        return None
    t = math.atan2(xi, -eta)
    u = 2.0 - rho
    v = _mod2pi(t + _HALF_PI - phi)
    return (t, -_HALF_PI, u, v) if t >= -_EPS and u <= _EPS and v <= _EPS else None


def _lrslr(x: float, y: float, phi: float) -> Lengths | None:
    xi, eta = x + math.sin(phi), y - 1.0 - math.cos(phi)
    rho = math.hypot(xi, eta)
    if rho < 2.0:
        return None
    u = 4.0 - math.sqrt(rho * rho - 4.0)
    if u > _EPS:
        return None
    t = _mod2pi(math.atan2((4.0 - u) * xi - 2.0 * eta, -2.0 * xi + (u - 4.0) * eta))
    v = _mod2pi(t - phi)
    return (t, -_HALF_PI, u, -_HALF_PI, v) if t >= -_EPS and v >= -_EPS else None


#: (base solution, piece types, whether the backwards variants are distinct words)
_BASES = (
    (_lsl, "LSL", False), (_lsr, "LSR", False), (_lrl, "LRL", True), (_lrlr_a, "LRLR", False),
    (_lrlr_b, "LRLR", False), (_lrsl, "LRSL", True), (_lrsr, "LRSR", True), (_lrslr, "LRSLR", False),
)
_SWAP = str.maketrans("LR", "RL")
_KAPPA = {"L": 1.0, "R": -1.0, "S": 0.0}


def _candidates(x: float, y: float, phi: float) -> list[tuple[str, Lengths]]:
    """Every candidate word for the goal (x, y, phi) in the start frame scaled by 1 / rho, not driven to
    verify it (:func:`_lands`): (types, signed lengths in units of rho)."""
    out = []
    cp, sp = math.cos(phi), math.sin(phi)
    xb, yb = x * cp + y * sp, x * sp - y * cp
    for base, types, backwards in _BASES:
        for fx, fy, back in ((x, y, False), (xb, yb, True)) if backwards else ((x, y, False),):
            for flip, refl in ((False, False), (True, False), (False, True), (True, True)):
                lengths = base(-fx if flip else fx, -fy if refl else fy, -phi if flip != refl else phi)
                if lengths is None:
                    continue
                if flip:
                    lengths = tuple(-v for v in lengths)
                word = types.translate(_SWAP) if refl else types
                if back:
                    word, lengths = word[::-1], lengths[::-1]
                out.append((word, lengths))
    return out


def _lands(word: str, lengths: Lengths, x: float, y: float, phi: float) -> bool:
    """Whether the candidate, driven from the origin, ends within ``_VERIFY_TOL`` of (x, y, phi)."""
    ex, ey, eth = 0.0, 0.0, 0.0
    for t, v in zip(word, lengths):
        ex, ey, eth = _drive(ex, ey, eth, _KAPPA[t], v)
    return math.hypot(ex - x, ey - y) + abs(_mod2pi(eth - phi)) < _VERIFY_TOL


def _pose_rows(q: object, name: str) -> np.ndarray:
    a = np.asarray(q, dtype=np.float64)
    a = a[None, :] if a.ndim == 1 else a
    if a.ndim != 2 or a.shape[1] < 3 or not np.all(np.isfinite(a[:, :3])):
        raise InputError(f"{name} must be finite poses (3,) or (N, 3), got shape {np.shape(q)}")
    return a[:, :3]


def _normalised(q0: tuple[float, float, float], q1: tuple[float, float, float], rho: float) -> tuple[float, float, float]:
    dx, dy = q1[0] - q0[0], q1[1] - q0[1]
    c, s = math.cos(q0[2]), math.sin(q0[2])
    return (c * dx + s * dy) / rho, (-s * dx + c * dy) / rho, _mod2pi(q1[2] - q0[2])


def _rho(rho: float) -> float:
    r = check_finite_scalar(rho, "rho")
    if r <= 0:
        raise InputError(f"rho must be positive, got {r}")
    return r


def rs_distance(q0: object, q1: object, rho: float) -> np.ndarray:
    """Length (N,) [m] of the shortest Reeds-Shepp path from each pose of ``q0`` (N, 3) to ``q1`` (3,) (the
    search's heuristic: the words are not driven to verify them, which :func:`rs_paths` does)."""
    a, b, r = _pose_rows(q0, "q0"), tuple(_pose_rows(q1, "q1")[0].tolist()), _rho(rho)
    return np.array([RSQuery(tuple(p), b, r).distance for p in a.tolist()])


def rs_paths(q0: object, q1: object, rho: float, reverse_cost: float = 0.0, cusp_cost: float = 0.0,
             limit: int | None = None) -> list[RSPath]:
    """All Reeds-Shepp paths from one pose ``q0`` (3,) to ``q1`` (3,), cheapest first, by length plus
    ``reverse_cost`` times the reverse length plus ``cusp_cost`` [m] per cusp; only the ``limit`` cheapest
    when given (the candidates beyond them are not driven to verify them, which a search's shot saves)."""
    a, b, r = tuple(_pose_rows(q0, "q0")[0].tolist()), tuple(_pose_rows(q1, "q1")[0].tolist()), _rho(rho)
    return RSQuery(a, b, r).paths(reverse_cost, cusp_cost, limit)


class RSQuery:
    """The Reeds-Shepp words between two poses (x, y, theta tuples) for turning radius ``rho`` [m], computed
    once: :attr:`distance` (the shortest length, what :func:`rs_distance` returns) and :meth:`paths` (what
    :func:`rs_paths` returns). A search asks both of one state (its heuristic and its shot)."""

    def __init__(self, q0: tuple[float, float, float], q1: tuple[float, float, float], rho: float) -> None:
        self.q0, self.rho = q0, rho
        self.goal = _normalised(q0, q1, rho)
        self.words = _candidates(*self.goal)

    @property
    def distance(self) -> float:
        """Length [m] of the shortest word."""
        return self.rho * min(sum(abs(v) for v in w[1]) for w in self.words)

    def paths(self, reverse_cost: float = 0.0, cusp_cost: float = 0.0, limit: int | None = None) -> list[RSPath]:
        """The verified paths, cheapest first (see :func:`rs_paths`), at most ``limit`` of them."""
        r = self.rho
        ranked = []
        for i, (word, lengths) in enumerate(self.words):
            signed = [v for v in lengths if abs(v) > 1e-9]
            cusps = sum(1 for a, b in zip(signed[:-1], signed[1:]) if (a < 0) != (b < 0))
            back = -sum(v for v in signed if v < 0)
            cost = r * (sum(abs(v) for v in signed) + reverse_cost * back) + cusp_cost * cusps
            ranked.append((cost, i))
        ranked.sort()
        uniq: dict[tuple, RSPath] = {}
        for _, i in ranked:
            if limit is not None and len(uniq) >= limit:
                break
            word, lengths = self.words[i]
            keep = [(t, v * r) for t, v in zip(word, lengths) if abs(v) > 1e-9] or [("S", 0.0)]
            path = RSPath(tuple(t for t, _ in keep), tuple(v for _, v in keep), r)
            k = (path.types, tuple(round(v, 9) for v in path.lengths))
            if k not in uniq and _lands(word, lengths, *self.goal):
                uniq[k] = path
        return list(uniq.values())


def rs_shortest(q0: object, q1: object, rho: float) -> RSPath:
    """The shortest Reeds-Shepp path from ``q0`` (3,) to ``q1`` (3,)."""
    return min(rs_paths(q0, q1, rho), key=lambda p: p.length)


def piece_samples(pieces: list[tuple[float, float, float, float, float]], spacing: float) -> np.ndarray:
    """How many rows (P,) :func:`sample_pieces` gives each piece before the last row."""
    return np.array([max(int(math.ceil(abs(p[4]) / spacing - 1e-9)), 1) for p in pieces])


def sample_pieces(pieces: list[tuple[float, float, float, float, float]], spacing: float) -> np.ndarray:
    """Sample pieces ``(x, y, theta, kappa, signed length)`` at most ``spacing`` [m] apart in driving order:
    rows x, y, theta, kappa, direction. ``kappa`` and ``direction`` are those of the piece that follows
    each row (at a cusp the row is the end of the previous piece, with the next piece's direction); the
    last row is the end of the last piece, with the last piece's values."""
    n = piece_samples(pieces, spacing)
    arr = np.repeat(np.asarray(pieces, dtype=np.float64), n, axis=0)
    first = np.repeat(np.cumsum(n) - n, n)
    frac = (np.arange(arr.shape[0]) - first) / np.repeat(n, n)
    x, y, th, k, length = arr.T
    s = length * frac
    th1 = th + k * s
    small = np.abs(k * s) < 1e-12
    ks = np.where(small, 1.0, k)
    px = np.where(small, x + s * np.cos(th), x + (np.sin(th1) - np.sin(th)) / ks)
    py = np.where(small, y + s * np.sin(th), y + (np.cos(th) - np.cos(th1)) / ks)
    rows = np.column_stack([px, py, th1, k, np.where(length >= 0, 1.0, -1.0)])
    lx, ly, lth, lk, ll = pieces[-1]
    end = _drive(lx, ly, lth, lk, ll)
    return np.vstack([rows, [[end[0], end[1], end[2], lk, 1.0 if ll >= 0 else -1.0]]])
