"""Category mixes: how often each category appears, as a fixed cycle the generator walks through.

The generator gives scenario ``k`` the category ``categories[k % len(categories)]``. A mix (category ->
fraction) becomes such a sequence by :func:`mix_cycle`: :data:`CYCLE` slots, each category's share
rounded by largest remainder, interleaved by smooth weighted round robin so that every prefix of a split
is close to the mix. Scenario ``k`` still depends only on ``(seed, k)`` and the cycle.

Named mixes (:data:`MIXES`), used by the fixed splits of the same name (``storage.SPLITS``):

- ``hard``: the four families at 12.5 % each (50 %) and the ten tight variants at 5 % each (50 %);
- ``train-mix`` and ``val-mix``: the six original categories at 1/12 each (50 %), the four families at
  6.25 % each (25 %) and the ten tight variants at 2.5 % each (25 %): a broader training world that keeps
  today's categories at half of the data;
- ``train-hard``: the six original categories at 1/15 each (40 %), the four families at 11/240 each
  (18.3 %) and the ten tight variants at 1/24 each (41.7 %): the data of stage 4 of the bundled network,
  which weights the tight variants (half of ``hard``, where the network was weakest) higher while keeping
  40 % of today's categories;
- ``train-city``: problems on city street maps only (:mod:`.city_split`), through the conservative window;
- ``train-city-hard``: half ``train-city``, half ``train-hard``: scenes drawn the way streets look beside
  the path-first families and the maneuvers at the limits.
"""

from __future__ import annotations

import math
from typing import Mapping

from ..errors import InputError
from .scenario import ALL_CATEGORIES, CATEGORIES, CITY, FAMILIES, TIGHT_CATEGORIES

#: Length of the category cycle of a mix (divisible by 12, 16 and 40, so the named mixes are exact).
CYCLE = 240

HARD_MIX: dict[str, float] = {**{c: 0.125 for c in FAMILIES}, **{c: 0.05 for c in TIGHT_CATEGORIES}}
TRAIN_MIX: dict[str, float] = {**{c: 0.5 / len(CATEGORIES) for c in CATEGORIES}, **{c: 0.0625 for c in FAMILIES},
                               **{c: 0.025 for c in TIGHT_CATEGORIES}}
TRAIN_HARD_MIX: dict[str, float] = {**{c: 16 / CYCLE for c in CATEGORIES}, **{c: 11 / CYCLE for c in FAMILIES},
                                    **{c: 10 / CYCLE for c in TIGHT_CATEGORIES}}
TRAIN_CITY_MIX: dict[str, float] = {CITY: 1.0}
TRAIN_CITY_HARD_MIX: dict[str, float] = {CITY: 0.5, **{c: w / 2 for c, w in TRAIN_HARD_MIX.items()}}
#: Named mixes: name -> category -> fraction (sums to 1).
MIXES: dict[str, dict[str, float]] = {"hard": HARD_MIX, "train-mix": TRAIN_MIX, "val-mix": TRAIN_MIX,
                                      "train-hard": TRAIN_HARD_MIX, "train-city": TRAIN_CITY_MIX,
                                      "train-city-hard": TRAIN_CITY_HARD_MIX, "city": TRAIN_CITY_MIX}


def check_weights(weights: Mapping[str, float]) -> dict[str, float]:
    """The mix normalised to sum 1; raises :class:`InputError` on unknown names or bad weights."""
    if not isinstance(weights, Mapping) or not weights:
        raise InputError("a mix needs at least one category with a positive weight")
    unknown = [c for c in weights if c not in ALL_CATEGORIES]
    if unknown:
        raise InputError(f"unknown categories {unknown} in the mix; choose from {', '.join(ALL_CATEGORIES)}")
    out = {}
    for c, w in weights.items():
        if isinstance(w, bool) or not isinstance(w, (int, float)) or not math.isfinite(w) or w < 0:
            raise InputError(f"the weight of {c} must be a non-negative number, got {w!r}")
        if w > 0:
            out[c] = float(w)
    total = sum(out.values())
    if total <= 0:
        raise InputError("a mix needs at least one category with a positive weight")
    return {c: w / total for c, w in out.items()}


def mix_cycle(weights: Mapping[str, float], length: int = CYCLE) -> tuple[str, ...]:
    """The category sequence (``length`` slots) of a mix: counts by largest remainder (every category
    with a positive weight gets at least one slot), interleaved by smooth weighted round robin."""
    mix = check_weights(weights)
    if length < len(mix):
        raise InputError(f"a cycle of {length} slots cannot hold {len(mix)} categories")
    names = list(mix)
    exact = [mix[c] * length for c in names]
    counts = [max(int(math.floor(e)), 1) for e in exact]
    order = sorted(range(len(names)), key=lambda i: (-(exact[i] - math.floor(exact[i])), i))
    k = 0
    while sum(counts) < length:
        counts[order[k % len(order)]] += 1
        k += 1
    while sum(counts) > length:
        i = max(range(len(names)), key=lambda j: (counts[j] - exact[j], -j))
        counts[i] -= 1
    current = [0] * len(names)
    out = []
    for _ in range(length):
        for i, c in enumerate(counts):
            current[i] += c
        best = max(range(len(names)), key=lambda i: (current[i], -i))
        current[best] -= length
        out.append(names[best])
    return tuple(out)


def parse_mix(text: str) -> dict[str, float]:
    """A mix from ``"u_turn=0.1,chicane=0.2,..."`` (weights are normalised) or a name of :data:`MIXES`."""
    if text in MIXES:
        return dict(MIXES[text])
    out: dict[str, float] = {}
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        name, eq, value = part.partition("=")
        if not eq:
            raise InputError(f"a mix is NAME=WEIGHT,... or one of {', '.join(MIXES)}; got {part!r}")
        try:
            out[name.strip()] = float(value)
        except ValueError:
            raise InputError(f"the weight of {name.strip()} must be a number, got {value!r}") from None
    return check_weights(out)
