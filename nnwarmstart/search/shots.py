"""Analytic expansion to the goal: forward Dubins curves (the six words, their lengths for a turning
radius, the obstacle-free distance used by the heuristic, and the pieces of a chosen word)."""

from __future__ import annotations

import math

import numpy as np


_TWO_PI = 2.0 * math.pi
#: Dubins words: curvature signs (+1 left, 0 straight, -1 right) of their three pieces.
DUBINS_WORDS: tuple[tuple[int, int, int], ...] = ((1, 0, 1), (-1, 0, -1), (1, 0, -1), (-1, 0, 1), (-1, 1, -1), (1, -1, 1))


def _dubins_word_lengths(x0: float, y0: float, th0: float, x1: float, y1: float, th1: float,
                         rho: float) -> list[tuple[float, float, float] | None]:
    """Piece lengths [m] of the six Dubins words of :data:`DUBINS_WORDS` (None where a word does not
    exist), in plain floats: the search calls this for a handful of poses at a time, where numpy's
    per-call overhead would dominate."""
    dx, dy = x1 - x0, y1 - y0
    d = math.hypot(dx, dy) / rho
    phi = math.atan2(dy, dx)
    a, b = (th0 - phi) % _TWO_PI, (th1 - phi) % _TWO_PI
    sa, sb, ca, cb, cab = math.sin(a), math.sin(b), math.cos(a), math.cos(b), math.cos(a - b)
    out: list[tuple[float, float, float] | None] = [None] * 6
    p2 = 2.0 + d * d - 2.0 * cab + 2.0 * d * (sa - sb)  # LSL
    if p2 >= 0:
        t1 = math.atan2(cb - ca, d + sa - sb)
        out[0] = ((t1 - a) % _TWO_PI, math.sqrt(p2), (b - t1) % _TWO_PI)
    p2 = 2.0 + d * d - 2.0 * cab + 2.0 * d * (sb - sa)  # RSR
    if p2 >= 0:
        t1 = math.atan2(ca - cb, d - sa + sb)
        out[1] = ((a - t1) % _TWO_PI, math.sqrt(p2), (t1 - b) % _TWO_PI)
    p2 = -2.0 + d * d + 2.0 * cab + 2.0 * d * (sa + sb)  # LSR
    if p2 >= 0:
        p = math.sqrt(p2)
        t2 = math.atan2(-ca - cb, d + sa + sb) - math.atan2(-2.0, p)
        out[2] = ((t2 - a) % _TWO_PI, p, (t2 - b) % _TWO_PI)
    p2 = d * d - 2.0 + 2.0 * cab - 2.0 * d * (sa + sb)  # RSL
    if p2 >= 0:
        p = math.sqrt(p2)
        t2 = math.atan2(ca + cb, d - sa - sb) - math.atan2(2.0, p)
        out[3] = ((a - t2) % _TWO_PI, p, (b - t2) % _TWO_PI)
    c = (6.0 - d * d + 2.0 * cab + 2.0 * d * (sa - sb)) / 8.0  # RLR
    if abs(c) <= 1.0:
        p = (_TWO_PI - math.acos(c)) % _TWO_PI
        t = (a - math.atan2(ca - cb, d - sa + sb) + p / 2.0) % _TWO_PI
        out[4] = (t, p, (a - b - t + p) % _TWO_PI)
    c = (6.0 - d * d + 2.0 * cab + 2.0 * d * (sb - sa)) / 8.0  # LRL
    if abs(c) <= 1.0:
        p = (_TWO_PI - math.acos(c)) % _TWO_PI
        t = (-a - math.atan2(ca - cb, d + sa - sb) + p / 2.0) % _TWO_PI
        out[5] = (t, p, (b - a - t + p) % _TWO_PI)
    return [None if w is None else (w[0] * rho, w[1] * rho, w[2] * rho) for w in out]


def dubins_words(q0: np.ndarray, q1: np.ndarray, rho: float) -> np.ndarray:
    """Lengths (n, 6, 3) [m] of the three pieces of every Dubins word of :data:`DUBINS_WORDS` from
    poses ``q0`` (n, 3) to ``q1`` (3,) with turning radius ``rho``; NaN where a word does not exist."""
    x1, y1, th1 = (float(v) for v in q1)
    out = np.full((q0.shape[0], 6, 3), np.nan)
    for i, (x0, y0, th0) in enumerate(np.asarray(q0, dtype=np.float64)[:, :3].tolist()):
        for w, lengths in enumerate(_dubins_word_lengths(x0, y0, th0, x1, y1, th1, rho)):
            if lengths is not None:
                out[i, w] = lengths
    return out


def dubins_distance(q0: np.ndarray, q1: np.ndarray, rho: float) -> np.ndarray:
    """Length (n,) [m] of the shortest forward Dubins path from each pose of ``q0`` (n, 3) to ``q1``."""
    x1, y1, th1 = (float(v) for v in q1)
    return np.array([min(sum(w) for w in _dubins_word_lengths(x0, y0, th0, x1, y1, th1, rho) if w is not None)
                     for x0, y0, th0 in np.asarray(q0, dtype=np.float64)[:, :3].tolist()])


def _dubins_pieces(q0: np.ndarray, word: tuple[int, int, int], lengths: np.ndarray,
                   kappa_max: float) -> list[tuple[float, float, float, float, float]]:
    """Pieces (x, y, theta, kappa, length) of ``word`` with piece ``lengths`` from ``q0``; the pose after each
    piece by :func:`~nnwarmstart.search.lattice.arc_poses`' formula on plain floats (a shot builds a few
    words per expansion)."""
    pieces = []
    x, y, th = (float(v) for v in q0)
    for sign, length in zip(word, lengths.tolist()):
        if length <= 1e-9:
            continue
        k = sign * kappa_max
        pieces.append((x, y, th, k, length))
        th1 = th + k * length
        if abs(k * length) < 1e-9:
            x, y = x + length * math.cos(th + 0.5 * k * length), y + length * math.sin(th + 0.5 * k * length)
        else:
            x, y = x + (math.sin(th1) - math.sin(th)) / k, y + (math.cos(th) - math.cos(th1)) / k
        th = th1
    return pieces
