"""Reader for the paper's dataset format (docs/design.md §8) into :class:`Scenario` objects.

``data/{train,val,test}/all/<name>.png`` is a map image (grey values above 0.5 are free, others are
obstacles) whose pixel centres sit at ``x = (120 - r) * 0.2``, ``y = (64 - c) * 0.2`` for row ``r``,
column ``c`` (forward is up, left is left); ``<name>.path`` holds one task per line: a scalar, then
``(x, y, theta, b)`` tuples of a State Lattice path whose first tuple is the start and last the goal,
``b`` a steering angle (``kappa = tan(b) / 2.5``).

The paper's window is offset half a cell from ours, so the map is resampled conservatively into
the local window: a local cell is occupied when it overlaps any occupied pixel.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..errors import InputError, MapFileError
from ..geometry import Pose, to_local
from ..grid import OccupancyGrid
from .scenario import REFERENCE_POSES, Scenario

PAPER_RESOLUTION = 0.2
PAPER_WHEELBASE = 2.5
#: Pixel (row, column) whose centre is the car's origin.
PAPER_ORIGIN_PIXEL = (120, 64)
#: The paper drops tasks whose goal is this close to the start [m].
PAPER_MIN_DISTANCE = 5.0


def read_paper_map(path: str | Path) -> OccupancyGrid:
    """The map image in the car's frame, placed exactly (ROS convention, origin at a cell corner)."""
    from PIL import Image, UnidentifiedImageError

    path = Path(path)
    try:
        with Image.open(path) as img:
            pix = np.asarray(img.convert("L"), dtype=np.float64) / 255.0
    except FileNotFoundError as exc:
        raise MapFileError(f"{path}: no such map image") from exc
    except (UnidentifiedImageError, OSError, ValueError) as exc:
        raise MapFileError(f"{path}: not a readable image ({exc})") from exc
    h, w = pix.shape
    occupied = ~(pix > 0.5)
    r0, c0 = PAPER_ORIGIN_PIXEL
    res = PAPER_RESOLUTION
    origin = ((r0 - (h - 1)) * res - res / 2, (c0 - (w - 1)) * res - res / 2)
    return OccupancyGrid(occupied[::-1, ::-1].T, res, origin)


def read_paper_tasks(path: str | Path) -> list[np.ndarray]:
    """The tasks of a ``.path`` file: each an (M, 4) array of x, y, theta, kappa poses."""
    path = Path(path)
    try:
        lines = path.read_text().splitlines()
    except FileNotFoundError as exc:
        raise MapFileError(f"{path}: no such path file") from exc
    except (OSError, UnicodeDecodeError) as exc:
        raise MapFileError(f"{path}: not a readable path file ({exc})") from exc
    tasks = []
    for n, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            values = np.array(line.split(), dtype=np.float64)
        except ValueError as exc:
            raise MapFileError(f"{path}:{n}: not a list of numbers") from exc
        if values.size < 9 or (values.size - 1) % 4 or not np.all(np.isfinite(values)):
            raise MapFileError(f"{path}:{n}: expected a scalar and at least two finite (x, y, theta, b) tuples")
        poses = values[1:].reshape(-1, 4).copy()
        poses[:, 3] = np.tan(poses[:, 3]) / PAPER_WHEELBASE
        tasks.append(poses)
    return tasks


def resample_poses(poses: np.ndarray, n: int = REFERENCE_POSES) -> np.ndarray:
    """``n`` poses evenly spaced in arc length along a pose polyline (headings unwrapped first)."""
    seg = np.hypot(np.diff(poses[:, 0]), np.diff(poses[:, 1]))
    keep = np.concatenate([[True], seg > 1e-9])
    poses = poses[keep]
    s = np.concatenate([[0.0], np.cumsum(seg[keep[1:]])])
    if s[-1] <= 0:
        raise InputError("a reference path must have positive length")
    t = np.linspace(0.0, s[-1], n)
    theta = np.unwrap(poses[:, 2])
    out = np.stack([np.interp(t, s, poses[:, 0]), np.interp(t, s, poses[:, 1]), np.interp(t, s, theta),
                    np.interp(t, s, poses[:, 3])], -1)
    out[:, 2] = (out[:, 2] + math.pi) % (2 * math.pi) - math.pi
    return out


def read_paper_file(png: str | Path, min_distance: float = PAPER_MIN_DISTANCE) -> list[Scenario]:
    """Every task of one map (``<name>.png`` and ``<name>.path``) whose goal is more than
    ``min_distance`` metres away and ahead of the start."""
    png = Path(png)
    grid = read_paper_map(png)
    out = []
    for poses in read_paper_tasks(png.with_suffix(".path")):
        start = Pose(*poses[0, :3], kappa=poses[0, 3])
        local = to_local(poses, start)
        gx, gy = local[-1, :2]
        if math.hypot(gx, gy) <= min_distance or gx <= 0:
            continue
        ref = resample_poses(local)
        ref[0] = (0.0, 0.0, 0.0, start.kappa)
        ref[-1] = local[-1]
        out.append(Scenario(grid.local(start), Pose(0.0, 0.0, 0.0, start.kappa), Pose.from_array(local[-1]), ref, "paper"))
    return out


def read_paper_dataset(root: str | Path, split: str, min_distance: float = PAPER_MIN_DISTANCE,
                       limit: int | None = None) -> list[Scenario]:
    """The tasks of one split (``train``, ``val`` or ``test``) under ``root`` (the folder holding
    ``{split}/all/`` or ``data/{split}/all/``), maps in name order; at most ``limit`` tasks."""
    root = Path(root)
    folder = next((p for p in (root / split / "all", root / "data" / split / "all", root / split) if p.is_dir()), None)
    if folder is None:
        raise MapFileError(f"{root}: no '{split}/all' folder of the paper's dataset")
    out: list[Scenario] = []
    for png in sorted(folder.glob("*.png")):
        if not png.with_suffix(".path").exists():
            continue
        out.extend(read_paper_file(png, min_distance))
        if limit is not None and len(out) >= limit:
            return out[:limit]
    return out
