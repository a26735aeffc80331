"""Single-scenario files written by hand: a small JSON naming a map file, the start and the goal.

Example (paths relative to the JSON file; poses as ``[x, y, theta]`` or ``[x, y, theta, kappa]``
lists or ``{"x": .., "y": .., "theta": .., "kappa": ..}`` objects, in the map's frame)::

    {"map": "parking.png", "resolution": 0.2, "origin": [-1.4, -12.8],
     "start": [0.0, 0.0, 0.0, 0.05], "goal": [12.0, 6.5, 1.57],
     "reference": [[0, 0, 0, 0.05], ...], "category": "custom"}

``map`` may be a PNG/PGM image (dark = occupied; ``resolution`` and ``origin`` apply, defaulting
to the paper's local window), a ROS ``map_server`` YAML (carries its own resolution and origin) or
a ``.npy`` array (row 0 = lowest y). :func:`load` resamples the map into the start's local window
(the network's view); ``load(path, window=False)`` keeps the user's map, frame and resolution as
they are, which is how ``nnws eval --scenarios`` plans and judges a file. ``category`` is any name.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import GoalError, InputError, MapFileError
from ..geometry import Pose, to_local
from ..grid import OccupancyGrid
from .scenario import Scenario

_KEYS = {"map", "resolution", "origin", "start", "goal", "reference", "category"}


def _pose(value: Any, name: str, path: Path) -> Pose:
    if isinstance(value, dict):
        unknown = set(value) - {"x", "y", "theta", "kappa"}
        if unknown or not {"x", "y", "theta"} <= set(value):
            raise MapFileError(f"{path}: '{name}' needs keys x, y, theta (and optionally kappa), got {sorted(value)}")
        value = [value["x"], value["y"], value["theta"], value.get("kappa", 0.0)]
    if not isinstance(value, (list, tuple)) or len(value) not in (3, 4):
        raise MapFileError(f"{path}: '{name}' must be [x, y, theta] or [x, y, theta, kappa]")
    try:
        return Pose.from_array(value)
    except InputError as exc:
        raise InputError(f"{path}: '{name}': {exc}") from exc


def _is_origin(p: Pose) -> bool:
    return p.x == 0.0 and p.y == 0.0 and p.theta == 0.0


def load(path: str | Path, window: bool = True) -> Scenario:
    """Read a scenario JSON file. With ``window`` (default) the result is in the start's frame on the
    local window; with ``window=False`` it is the file's own map, start, goal and reference, unchanged.
    Either way a goal behind the start or on it raises :class:`GoalError`."""
    path = Path(path)
    try:
        meta = json.loads(path.read_text())
    except FileNotFoundError as exc:
        raise MapFileError(f"{path}: no such scenario file") from exc
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise MapFileError(f"{path}: not a readable JSON scenario ({exc})") from exc
    if not isinstance(meta, dict):
        raise MapFileError(f"{path}: a scenario file must hold a JSON object")
    missing = [k for k in ("map", "start", "goal") if k not in meta]
    if missing:
        raise MapFileError(f"{path}: missing {', '.join(repr(k) for k in missing)}")
    unknown = sorted(set(meta) - _KEYS)
    if unknown:
        raise MapFileError(f"{path}: unknown keys {unknown}; allowed: {sorted(_KEYS)}")
    if not isinstance(meta["map"], str) or not meta["map"]:
        raise MapFileError(f"{path}: 'map' must name a map file")
    map_path = Path(meta["map"])
    if not map_path.is_absolute():
        map_path = path.parent / map_path
    res = meta.get("resolution")
    origin = meta.get("origin")
    try:
        if map_path.suffix.lower() in (".yaml", ".yml"):
            if res is not None or origin is not None:
                raise MapFileError(f"{path}: a ROS YAML map carries its own resolution and origin; remove them")
            grid = OccupancyGrid.load(map_path)
        else:
            if origin is not None and (not isinstance(origin, (list, tuple)) or len(origin) < 2):
                raise MapFileError(f"{path}: 'origin' must be [x, y]")
            grid = OccupancyGrid.load(map_path, resolution=res,
                                      origin=None if origin is None else (origin[0], origin[1]))
    except MapFileError:
        raise
    except InputError as exc:
        raise InputError(f"{path}: {exc}") from exc
    start = _pose(meta["start"], "start", path)
    goal = _pose(meta["goal"], "goal", path)
    reference = meta.get("reference")
    ref = None
    if reference is not None:
        try:
            ref = np.asarray(reference, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise MapFileError(f"{path}: 'reference' must be a list of [x, y, theta, kappa] poses") from exc
        if ref.ndim != 2 or ref.shape[1] not in (3, 4) or ref.shape[0] < 2 or not np.all(np.isfinite(ref)):
            raise MapFileError(f"{path}: 'reference' must be a list of at least 2 finite [x, y, theta(, kappa)] poses")
        if ref.shape[1] == 3:
            ref = np.concatenate([ref, np.zeros((len(ref), 1))], 1)
    rel = goal.relative_to(start)
    if rel.x <= 0.0:
        raise GoalError(f"{path}: the goal lies behind the start (x = {rel.x:.3f} m in the start's frame)")
    if math.hypot(rel.x, rel.y) < 1e-6:
        raise GoalError(f"{path}: the goal coincides with the start")
    if window and not _is_origin(start):
        grid = grid.local(start)
        goal = rel
        if ref is not None:
            ref = to_local(ref, start)
        start = Pose(0.0, 0.0, 0.0, start.kappa)
    elif window and (grid.shape != (128, 128) or grid.origin != (-1.4, -12.8) or grid.resolution != 0.2):
        grid = grid.local(start)
    category = meta.get("category", "custom")
    if not isinstance(category, str) or not category.strip():
        raise MapFileError(f"{path}: 'category' must be a non-empty string")
    return Scenario(grid, start, goal, ref, category)


def save(scenario: Scenario, path: str | Path) -> Path:
    """Write ``scenario`` as ``path`` (JSON) plus a PNG map beside it (same stem); :func:`load` reads it back."""
    if not isinstance(scenario, Scenario):
        raise InputError(f"expected a Scenario, got {type(scenario).__name__}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    image = path.with_suffix(".png")
    scenario.grid.to_image(image)
    s, g = scenario.start, scenario.goal
    meta: dict[str, Any] = {
        "map": image.name,
        "resolution": scenario.grid.resolution,
        "origin": list(scenario.grid.origin),
        "start": [s.x, s.y, s.theta, s.kappa],
        "goal": [g.x, g.y, g.theta, g.kappa],
        "category": scenario.category,
    }
    if scenario.reference is not None:
        meta["reference"] = [[float(v) for v in row] for row in scenario.reference]
    path.write_text(json.dumps(meta, indent=1))
    return path
