"""Reference paths for generated scenarios: curvature piecewise linear in arc length, integrated finely.

A path starts at the origin heading +x (the start frame) with curvature ``kappa0``; every change of
curvature is a linear ramp (a clothoid) at a bounded rate, so curvature and its rate stay bounded.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: Arc-length step [m] of the fine integration of a profile.
DS = 0.02
#: Bound on a generated path's curvature as a fraction of the vehicle's limit (the builders receive
#: ``limit = CURVATURE_FRACTION * kappa_max``).
CURVATURE_FRACTION = 0.95


class CurvatureProfile:
    """Builder of a piecewise-linear curvature profile ``kappa(s)`` [1/m] over arc length ``s`` [m].

    ``rate`` bounds ``|dkappa/ds|`` [1/m^2] of every ramp; ``kappa_limit`` bounds ``|kappa|``.
    """

    def __init__(self, kappa0: float, rate: float, kappa_limit: float) -> None:
        self.rate = float(rate)
        self.kappa_limit = float(kappa_limit)
        self.s = [0.0]
        self.k = [float(kappa0)]
        self.heading = 0.0

    @property
    def length(self) -> float:
        return self.s[-1]

    @property
    def kappa(self) -> float:
        return self.k[-1]

    def _append(self, length: float, kappa: float) -> None:
        if length <= 1e-9:
            return
        self.heading += 0.5 * (self.k[-1] + kappa) * length
        self.s.append(self.s[-1] + length)
        self.k.append(kappa)

    def ramp(self, kappa: float) -> "CurvatureProfile":
        """Change curvature linearly to ``kappa`` (clipped to the limit) at the maximum rate."""
        kappa = float(np.clip(kappa, -self.kappa_limit, self.kappa_limit))
        self._append(abs(kappa - self.k[-1]) / self.rate, kappa)
        return self

    def hold(self, length: float) -> "CurvatureProfile":
        """Keep the current curvature for ``length`` metres."""
        self._append(float(length), self.k[-1])
        return self

    def _turn_heading(self, kt: float) -> float:
        kc, r = self.k[-1], self.rate
        return (kc + kt) * abs(kt - kc) / (2 * r) + kt * abs(kt) / (2 * r)

    def turn(self, delta: float, kappa_abs: float) -> "CurvatureProfile":
        """Turn by heading change ``delta`` [rad]: ramp to ``+-kappa_abs``, hold, ramp back to zero.

        If the ramps alone would overshoot, the peak curvature is lowered (bisection) so the
        heading change is exact.
        """
        kt = math.copysign(min(abs(kappa_abs), self.kappa_limit), delta)
        ramps = self._turn_heading(kt)
        if (delta - ramps) * kt >= 0 and abs(kt) > 1e-9:
            hold = (delta - ramps) / kt
            self.ramp(kt).hold(hold).ramp(0.0)
            return self
        lo, hi = -self.kappa_limit, self.kappa_limit
        for _ in range(40):
            mid = 0.5 * (lo + hi)
            if self._turn_heading(mid) < delta:
                lo = mid
            else:
                hi = mid
        self.ramp(0.5 * (lo + hi)).ramp(0.0)
        return self


@dataclass(frozen=True)
class DensePath:
    """A path sampled every :data:`DS` metres: arc length ``s`` (P,) [m] and ``poses`` (P, 4) x, y, theta, kappa."""

    s: np.ndarray
    poses: np.ndarray

    @property
    def length(self) -> float:
        return float(self.s[-1])

    def every(self, spacing: float) -> np.ndarray:
        """Poses (Q, 4) at most ``spacing`` metres apart, always including both ends."""
        step = max(int(spacing / DS + 1e-9), 1)
        idx = np.arange(0, len(self.s), step)
        if idx[-1] != len(self.s) - 1:
            idx = np.append(idx, len(self.s) - 1)
        return self.poses[idx]

    def resample(self, n: int) -> np.ndarray:
        """``n`` poses (n, 4) evenly spaced in arc length from start to end."""
        t = np.linspace(0.0, self.s[-1], n)
        return np.stack([np.interp(t, self.s, self.poses[:, c]) for c in range(4)], -1)


def integrate(profile: CurvatureProfile, ds: float = DS) -> DensePath:
    """Integrate a curvature profile from the origin (heading 0) with the trapezoidal rule."""
    s_nodes = np.asarray(profile.s)
    k_nodes = np.asarray(profile.k)
    n = max(int(math.ceil(s_nodes[-1] / ds)), 1) + 1
    s = np.linspace(0.0, s_nodes[-1], n)
    k = np.interp(s, s_nodes, k_nodes)
    h = np.diff(s)
    theta = np.concatenate([[0.0], np.cumsum(0.5 * (k[1:] + k[:-1]) * h)])
    c, sn = np.cos(theta), np.sin(theta)
    x = np.concatenate([[0.0], np.cumsum(0.5 * (c[1:] + c[:-1]) * h)])
    y = np.concatenate([[0.0], np.cumsum(0.5 * (sn[1:] + sn[:-1]) * h)])
    return DensePath(s, np.stack([x, y, theta, k], -1))
