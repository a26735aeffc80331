"""Scenarios named rather than held: a generated one by ``(seed, index, frame)``, a user's file by path.

An evaluation over a world-frame split at 0.05 m would hold 1280 x 1280 cells per scenario; a
source is a few numbers that a worker process turns into its scenario when it needs it
(:meth:`load`), so a run streams the split instead of keeping every map in memory.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Union

from .scenario import Scenario


@dataclass(frozen=True)
class GeneratedScenario:
    """Scenario ``index`` of ``seed`` in ``frame`` (``"window"`` or ``"world"``) at ``resolution`` [m]
    (world frame only; ``None`` = the generator's default), with the category cycle ``categories``
    (``None`` = the six originals; a mixed split's cycle from ``storage.split_categories``)."""

    seed: int
    index: int
    frame: str = "window"
    resolution: float | None = None
    categories: tuple[str, ...] | None = None

    @property
    def label(self) -> str:
        """How rows name it: ``seed:index``."""
        return f"{self.seed}:{self.index}"

    def category_hint(self) -> str:
        """The category (round robin over the generator's categories), known without generating."""
        from .scenario import CATEGORIES

        cats = self.categories or CATEGORIES
        return cats[self.index % len(cats)]

    def load(self) -> Scenario:
        """Generate the scenario (deterministic)."""
        from .generator import generate_one

        return generate_one(self.seed, self.index, self.categories, frame=self.frame, resolution=self.resolution)


@dataclass(frozen=True)
class ScenarioFile:
    """A scenario JSON file (see :mod:`nnwarmstart.scenarios.files`), read in its own map's frame
    and resolution (``window=False``) unless ``window`` is set."""

    path: str
    window: bool = False

    @property
    def label(self) -> str:
        """How rows name it: the file name."""
        return Path(self.path).name

    def category_hint(self) -> str:
        """The file's ``category`` if its JSON can be read, else ``"?"`` (for rows of unreadable files)."""
        try:
            meta = json.loads(Path(self.path).read_text())
        except (OSError, UnicodeDecodeError, ValueError):
            return "?"
        cat = meta.get("category", "custom") if isinstance(meta, dict) else None
        return cat if isinstance(cat, str) and cat.strip() else "?"

    def load(self) -> Scenario:
        """Read the file; raises the typed errors of :func:`nnwarmstart.scenarios.files.load`."""
        from .files import load

        return load(self.path, window=self.window)


#: Anything an evaluation accepts in place of a :class:`Scenario`.
ScenarioSource = Union[GeneratedScenario, ScenarioFile]
