"""A generic family, ``random_path``: random curvature profiles in random clutter, drawn to broaden a
training mix beyond the named families.

Every named family draws one kind of maneuver on one kind of map. A network trained on them learns those
kinds; a kind it never saw (leave-one-family-out, :mod:`eval.generalization`) it mostly misses. This
family draws none in particular, as domain randomization does: a path of two to six clothoid pieces whose
curvatures are random in sign and size (often near the limit, sometimes straight) and whose lengths are
random, so that turns of any heading change, S-bends and long arcs all occur; and a world of a random
mixture of the generators' own furniture: scattered objects near and away from the path, wall bands at
random offsets, obstacles hugging the path (:func:`.families.hug`), obstacles on the inside of its
turns (:func:`.families.inside_lobes`, which a path that cuts a turn would hit) and irregular fronts. It is never held
out and never judged as a family: it only widens what the network sees.
"""

from __future__ import annotations

import numpy as np

from .categories import Params, _scatter, world_noise
from .families import _side_walls, hug, inside_lobes
from .paths import CurvatureProfile
from .world import World

#: Name of the generic family.
RANDOM_PATH = "random_path"
#: Number of clothoid pieces (inclusive range) and the length [m] of a piece's constant-curvature part.
PIECES = (2, 6)
PIECE_HOLD = (0.3, 9.0)
#: A path stops growing once it is this long [m] (the goal must stay inside the 25.6 m window).
MAX_LENGTH = 26.0


def random_path(rng: np.random.Generator, kappa0: float, rate: float, limit: float) -> tuple[CurvatureProfile, Params]:
    """Two to six pieces; each ramps to a curvature that is zero (20 %) or of random sign with a size
    uniform in 0.3-1.0 of ``limit`` (half of them 0.8-1.0), then holds it; a short straight may end it."""
    p = CurvatureProfile(kappa0, rate, limit)
    for _ in range(int(rng.integers(PIECES[0], PIECES[1] + 1))):
        if rng.random() < 0.2:
            k = 0.0
        else:
            size = rng.uniform(0.8, 1.0) if rng.random() < 0.5 else rng.uniform(0.3, 1.0)
            k = float(rng.choice([-1.0, 1.0])) * size * limit
        p.ramp(k).hold(rng.uniform(*PIECE_HOLD))
        if p.length > MAX_LENGTH:
            break
    if rng.random() < 0.5:
        p.ramp(0.0).hold(rng.uniform(0.5, 3.0))
    return p, {}


def random_furnish(world: World, params: Params) -> None:
    """A random mixture of the generators' furniture around the path (each part drawn independently)."""
    rng = world.rng
    _scatter(world, int(rng.integers(2, 20)), near=float(rng.uniform(0.2, 0.8)))
    if rng.random() < 0.35:
        _side_walls(world, (rng.uniform(0.0, 3.0), rng.uniform(0.0, 3.0)),
                    (rng.uniform(0.5, 5.0), rng.uniform(0.5, 5.0)) if rng.random() < 0.5 else None)
    if rng.random() < 0.3:
        hug(world)
    if rng.random() < 0.35:
        inside_lobes(world)
    if rng.random() < 0.4:
        world.occ |= (world.dist > rng.uniform(1.5, 8.0)) & (world_noise(world) > rng.uniform(0.4, 0.7))
