"""One small exception hierarchy for every error the project raises on purpose.

Catch :class:`NNWarmstartError` to handle anything the library reports; the subclasses
also derive from the matching builtin (``ValueError``, ``OSError``) so generic handlers work.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np


class NNWarmstartError(Exception):
    """Base class of all errors raised deliberately by nnwarmstart, optimizer and eval."""


class InputError(NNWarmstartError, ValueError):
    """An argument has a wrong value (bad number, wrong type, out of range)."""


class ShapeError(InputError):
    """An array argument has the wrong shape."""


class NonFiniteError(InputError):
    """An argument contains NaN or infinity."""


class PoseError(InputError):
    """A pose is unusable: off the map, in collision, or outside the local window."""


class GoalError(PoseError):
    """The goal cannot be planned to: behind the start, too close, or out of reach."""


class GoalOutOfReachError(GoalError):
    """The goal pose lies outside the network's local window around the start: the network cannot plan to it
    (a goal whose pose is inside but whose footprint leaves the window is planned on the caller's cells)."""


class VehicleMismatchError(InputError):
    """A network, refiner or checker was built for another vehicle than the one it is used with."""


class MapFileError(NNWarmstartError, OSError):
    """A map or scenario file is missing, unreadable or malformed."""


class CheckpointError(NNWarmstartError, OSError):
    """A network checkpoint is corrupt, untrusted in form, or does not match the model."""


class CompileError(NNWarmstartError, RuntimeError):
    """The C compiler is missing or failed on generated code (the optimizer's compiled functions)."""


def as_float_array(
    value: Any, name: str, shape: Sequence[int | None] | None = None, *, finite: bool = True
) -> np.ndarray:
    """Convert ``value`` to a float64 array and check its shape (``None`` = any size) and finiteness."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be numeric, got {type(value).__name__}") from exc
    if shape is not None:
        ok = arr.ndim == len(shape) and all(s is None or s == d for s, d in zip(shape, arr.shape))
        if not ok:
            want = "(" + ", ".join("*" if s is None else str(s) for s in shape) + ")"
            raise ShapeError(f"{name} must have shape {want}, got {arr.shape}")
    if finite and not np.all(np.isfinite(arr)):
        raise NonFiniteError(f"{name} contains NaN or infinity")
    return arr


def check_finite_scalar(value: Any, name: str) -> float:
    """Return ``value`` as a finite float or raise :class:`InputError`/:class:`NonFiniteError`."""
    if isinstance(value, (bool, np.bool_)):
        raise InputError(f"{name} must be a number, got a bool")
    try:
        out = float(value)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be a number, got {type(value).__name__}") from exc
    if not np.isfinite(out):
        raise NonFiniteError(f"{name} must be finite, got {out}")
    return out
