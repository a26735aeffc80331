"""The refiner's exact verification on the caller's grid: footprint rectangles at dense poses against the
cells (a distance-field pre-test only skips work), curvature and reversal at dense parameters."""

from __future__ import annotations

import math

import numpy as np
from scipy.interpolate import BSpline

from nnwarmstart.bspline import curvature
from nnwarmstart.geometry import Pose
from nnwarmstart.grid import SQUARE_SLACK, OccupancyGrid
from nnwarmstart.collision import CONTACT_TOLERANCE, grown_corners, polygons_overlap

from .field import SplineField

_VERIFY_DISCS = 8  # discs along the car in the verification's distance-field pre-test


class _Verify:
    """The verification half of :class:`~optimizer.Refiner` (needs the compiled dense bases of :class:`_Build`)."""

    def verify_grow(self, spacing: float) -> float:
        """How much [m] the verification grows each footprint when poses are ``spacing`` [m] of arc apart.

        Between two poses the footprint sweeps area outside both rectangles only at the rear corner on
        the outside of the turn, which moves outward at ``kappa * rear`` per metre (the front corners move
        inward, and the front and rear edges sweep inside the next and the previous rectangle): so at
        ``|kappa| <= kappa_max`` the sweep lies within the two rectangles grown by
        ``kappa_max * rear * spacing``. Adding 2 mm covers the exact checker's own allowance on swept
        hulls (``eval.feasibility``) and :data:`~nnwarmstart.collision.CONTACT_TOLERANCE` (touching
        collides), so a verified path is one the checker accepts (docs/design.md §7, §11)."""
        return self.vehicle.kappa_max * self.vehicle.rear * spacing + 0.002 + CONTACT_TOLERANCE

    def unverifiable_ends(self, grid: OccupancyGrid, start: Pose, goal: Pose) -> str | None:
        """Why no path from ``start`` to ``goal`` can pass the verification on ``grid``, or None when one can:
        the verification tests the footprint at the start and goal poses themselves, grown by
        :meth:`verify_grow` (about 10 mm with the default car), so an end whose grown footprint overlaps an
        occupied cell or leaves the map fails every path, however good. The planner then skips the
        refinements (a search path may still be the plan: its margin near the ends is 2 mm). The test uses a
        footprint 1 um smaller than the verification's, so it never refuses what the verification could pass.
        Two rectangles: a fraction of a millisecond even on a 0.05 m map."""
        grow = self.verify_grow(self.config.verify_spacing)
        poses = np.array([[start.x, start.y, start.theta], [goal.x, goal.y, goal.theta]], dtype=float)
        hit = polygons_overlap(grid, grown_corners(self.vehicle, poses, grow - 1e-6), outside=True, rectangles=True)
        for name, blocked in zip(("start", "goal"), hit):
            if blocked:
                return (f"the {name} footprint lies within {grow * 1e3:.0f} mm of an occupied cell or the map's edge, "
                        "closer than the exact verification allows at the ends: no refined path can pass it")
        return None

    def _certified_clear(self, poses: np.ndarray, cover: SplineField, grow: float) -> np.ndarray:
        """Boolean (K,): poses whose footprint rectangle grown by ``grow`` [m] is certainly clear of every
        occupied cell and inside the map, by a signed distance array alone: ``cover.coeffs`` holds, at each
        node, a lower bound on the distance from that node's cell centre to the nearest occupied square or
        the outside of the map (the SQP's field: its coefficients are SDF values, of the grid or of a pooled
        region whose obstacles contain the grid's, and minus the distance outside it). The rectangle lies
        in ``_VERIFY_DISCS`` discs along the car, and a disc whose centre lies in a node's cell with value
        ``d`` keeps at least ``d - half diagonal - SQUARE_SLACK`` from every obstacle square (the SDF is
        1-Lipschitz; the slack because a node's value is the distance to the square of the occupied cell with
        the nearest *centre*, which can exceed the distance to the nearest square by up to (sqrt 2 - 1) / 2
        cells, as for offsets (0, 7) and (5, 5)), so a certified pose is one the exact test clears too: this
        only skips work."""
        veh, n = self.vehicle, _VERIFY_DISCS
        length = veh.front + veh.rear + 2.0 * grow
        half = length / (2 * n)
        body = np.column_stack([-veh.rear - grow + half * (2 * np.arange(n) + 1), np.zeros(n)])  # on the axis
        radius = math.hypot(half, veh.width / 2.0 + grow)
        r = cover.resolution
        ct, st = np.cos(poses[:, 2:3]), np.sin(poses[:, 2:3])
        j = np.floor((poses[:, 0:1] + ct * body[:, 0] - cover.origin[0]) / r).astype(np.int64)     # (K, n)
        i = np.floor((poses[:, 1:2] + st * body[:, 0] - cover.origin[1]) / r).astype(np.int64)
        h, w = cover.coeffs.shape
        inside = (i >= 0) & (i < h) & (j >= 0) & (j < w)
        d = cover.coeffs[np.clip(i, 0, h - 1), np.clip(j, 0, w - 1)]
        return np.all(inside & (d - r * (math.sqrt(0.5) + SQUARE_SLACK) > radius + 1e-9), axis=1)

    def _arc_samples(self, ctrl: np.ndarray, xy: np.ndarray, chord: np.ndarray,
                     spacing: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Positions, first derivatives and chords of samples at most ``spacing`` [m] apart, from the fine
        uniform samples ``xy`` and their ``chord`` s: parameters placed evenly in arc length (the fine
        samples' chords inverted), then every interval still too long halved until none is. A path whose
        speed varies by orders of magnitude (an iterate near a cusp) costs a few hundred samples more,
        where uniform parameters would need tens of thousands."""
        t_fine = np.linspace(0.0, 1.0, xy.shape[0])
        s = np.concatenate([[0.0], np.cumsum(chord)])
        n = int(math.ceil(s[-1] / (0.8 * spacing))) + 1
        t = np.unique(np.interp(np.linspace(0.0, s[-1], n), s, t_fine))
        spline = BSpline(self.knots, ctrl, self.config.degree)
        for _ in range(40):
            xy = spline(t)
            chord = np.hypot(*np.diff(xy, axis=0).T)
            long = np.flatnonzero(chord > spacing)
            if long.size == 0:
                break
            t = np.sort(np.concatenate([t, 0.5 * (t[long] + t[long + 1])]))
        return xy, spline.derivative()(t), chord

    def _verify(self, ctrl: np.ndarray, grid: OccupancyGrid,
                cover: SplineField | None = None) -> tuple[float, float | None, float]:
        """Exact verification on ``grid``: (arc length [m] in collision, arc length of the first colliding
        pose or None, largest excess of ``|kappa|`` over ``kappa_max`` [1/m], infinite where the direction of
        travel flips between dense samples). Footprint rectangles at poses
        at most ``verify_spacing`` of arc length apart (start and goal included) against the grid's own
        cells (:func:`nnwarmstart.collision.polygons_overlap`, off-map counts as collision), curvature at
        the dense parameters. ``cover``: the SQP's field (:meth:`_near_field`); poses its distances clear
        (:meth:`_certified_clear`) skip the exact test, which gives the same verdicts in less time."""
        xy, d1, d2 = np.split(self._dense_stack @ ctrl, 3)
        kappa = curvature(d1, d2)
        curv = float(max(0.0, np.abs(kappa).max() - self.vehicle.kappa_max))
        disp = np.diff(xy, axis=0)
        # the direction of travel flips (a cusp: unbounded curvature), as the exact checker tests it
        dx, dy, ux, uy = disp[:, 0], disp[:, 1], d1[:, 0], d1[:, 1]
        if (np.any(dx * ux[:-1] + dy * uy[:-1] <= 0) or np.any(dx * ux[1:] + dy * uy[1:] <= 0)
                or np.any(ux[:-1] * ux[1:] + uy[:-1] * uy[1:] <= 0)):
            curv = math.inf
        chord = np.hypot(*disp.T)
        step = self.config.verify_spacing
        if chord.max() > 0.5 * step:
            xy, d1 = self._fine_np[0] @ ctrl, self._fine_np[1] @ ctrl
            chord = np.hypot(*np.diff(xy, axis=0).T)
            if chord.max() > 0.5 * step:
                xy, d1, chord = self._arc_samples(ctrl, xy, chord, 0.5 * step)
        s = np.concatenate([[0.0], np.cumsum(chord)])
        # targets h apart: the first sample at or after each target is at most h + max(chord) <= step
        # after the previous one (the indices come sorted: repeats are neighbours)
        h = step - chord.max()
        keep = np.concatenate([np.searchsorted(s, np.arange(0.0, s[-1], h)), [s.size - 1]])
        keep = keep[np.concatenate([[True], keep[1:] != keep[:-1]])]
        keep = keep[keep < s.size]
        poses = np.column_stack([xy[keep], np.arctan2(d1[keep, 1], d1[keep, 0])])
        grow = self.verify_grow(step)
        hit = np.zeros(poses.shape[0], dtype=bool)
        todo = np.arange(poses.shape[0]) if cover is None else np.flatnonzero(~self._certified_clear(poses, cover, grow))
        if todo.size:
            hit[todo] = polygons_overlap(grid, grown_corners(self.vehicle, poses[todo], grow), outside=True,
                                         rectangles=True)
        if not hit.any():
            return 0.0, None, curv
        sk = s[keep]
        width = np.diff(np.concatenate([[sk[0]], 0.5 * (sk[1:] + sk[:-1]), [sk[-1]]]))
        return float(max(np.sum(width[hit]), 1e-9)), float(sk[np.argmax(hit)]), curv
