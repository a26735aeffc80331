"""Write a numeric routine once and run it on numpy arrays or torch tensors alike.

Functions in the core take ``xp = array_module(x)`` and use the operations numpy and torch
share (``cos``, ``stack``, ``maximum``, ``concatenate``...), so training (torch, differentiable)
and the optimizer/evaluator (numpy) use the very same geometry code.
"""

from __future__ import annotations

from types import ModuleType
from typing import Any

import numpy as np


def is_torch(x: Any) -> bool:
    """True for a torch tensor, without importing torch."""
    return type(x).__module__.startswith("torch")


def array_module(*xs: Any) -> ModuleType:
    """``torch`` if any argument is a tensor, else ``numpy``."""
    for x in xs:
        if is_torch(x):
            import torch

            return torch
    return np


def like(value: Any, ref: Any) -> Any:
    """``value`` (numpy or scalar) as an array of the same kind, dtype and device as ``ref``."""
    if is_torch(ref):
        import torch

        return torch.as_tensor(np.asarray(value), dtype=ref.dtype, device=ref.device)
    return np.asarray(value, dtype=np.result_type(ref, np.float64))
