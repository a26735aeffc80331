"""The planner checkpoint file: plain tensors and JSON metadata, read with ``torch.load(weights_only=True)``.

A checkpoint is a dict ``{"format", "format_version", "network" (JSON of NetConfig), "vehicle" (JSON of
the :class:`~nnwarmstart.footprint.Vehicle` the network was trained for), "meta" (JSON: training config,
epoch, metrics, software versions), "state_dict", and optionally "optimizer" and "rng"}``. Nothing in
it needs pickle's arbitrary code execution; anything else (a corrupt file, another format, weights that
do not fit the stated architecture) raises :class:`CheckpointError`.

Vehicle: older checkpoints have no "vehicle" entry; they were all trained for the paper's car, so they
load as ``Vehicle()`` (the default).

This module knows the file format only; building the network a checkpoint describes is
:func:`nnwarmstart.network.model_from_checkpoint`, one layer up (both are re-exported by
:mod:`nnwarmstart.checkpoint`).
"""

from __future__ import annotations

import json
import os
import platform
from dataclasses import asdict, fields
from pathlib import Path
from typing import Any, Mapping

import torch

from .errors import CheckpointError, InputError
from .footprint import Vehicle

FORMAT = "nnwarmstart-planner"
FORMAT_VERSION = 1


def software_versions() -> dict[str, str]:
    """Versions of Python, torch, numpy and nnwarmstart (stored in every checkpoint)."""
    import numpy

    from ._version import __version__

    return {"python": platform.python_version(), "torch": torch.__version__, "numpy": numpy.__version__,
            "nnwarmstart": __version__}


def save_checkpoint(path: str | Path, model: Any, meta: Mapping[str, Any] | None = None,
                    optimizer: torch.optim.Optimizer | None = None, rng: Mapping[str, torch.Tensor] | None = None) -> Path:
    """Write ``model`` (a :class:`PlannerNet`, with its ``vehicle``) and JSON-able ``meta`` atomically
    (temp file + rename)."""
    path = Path(path)
    info = dict(meta or {})
    info.setdefault("versions", software_versions())
    try:
        meta_json = json.dumps(info, sort_keys=True)
    except (TypeError, ValueError) as exc:
        raise InputError(f"checkpoint metadata must be JSON-serialisable: {exc}") from exc
    payload: dict[str, Any] = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "network": json.dumps(asdict(model.config)),
        "vehicle": json.dumps(asdict(model.vehicle)),
        "meta": meta_json,
        "state_dict": {k: v.detach().cpu().clone() for k, v in model.state_dict().items()},
    }
    if optimizer is not None:
        payload["optimizer"] = optimizer.state_dict()
    if rng is not None:
        payload["rng"] = dict(rng)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    torch.save(payload, tmp)
    os.replace(tmp, path)
    return path


def vehicle_from_dict(values: Mapping[str, Any]) -> Vehicle:
    """A :class:`Vehicle` from the mapping ``asdict(vehicle)`` wrote; unknown or missing keys raise
    :class:`InputError`."""
    known = {f.name for f in fields(Vehicle)}
    if not isinstance(values, Mapping) or set(values) != known:
        raise InputError(f"a stored vehicle needs exactly the keys {sorted(known)}, got "
                         f"{sorted(values) if isinstance(values, Mapping) else type(values).__name__}")
    return Vehicle(**dict(values))


def load_checkpoint(path: str | Path, map_location: str | torch.device = "cpu") -> dict[str, Any]:
    """Read and validate a checkpoint; ``network`` and ``meta`` come back as dicts, ``vehicle`` as a
    :class:`Vehicle` (``Vehicle()`` for checkpoints older than the entry)."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint {path} does not exist")
    try:
        data = torch.load(path, map_location=map_location, weights_only=True)
    except Exception as exc:  # torch raises many types for a damaged or unsafe file
        raise CheckpointError(f"checkpoint {path} is corrupt or not a plain-tensor file: {type(exc).__name__}: "
                              f"{str(exc).splitlines()[0] if str(exc) else ''}") from exc
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise CheckpointError(f"{path} is not an nnwarmstart planner checkpoint")
    if data.get("format_version") != FORMAT_VERSION:
        raise CheckpointError(f"{path} has checkpoint format version {data.get('format_version')}, "
                              f"this nnwarmstart reads version {FORMAT_VERSION}")
    try:
        data["network"] = json.loads(data["network"])
        data["meta"] = json.loads(data["meta"])
        data["vehicle"] = vehicle_from_dict(json.loads(data["vehicle"])) if "vehicle" in data else Vehicle()
    except (KeyError, TypeError, ValueError) as exc:  # InputError is a ValueError: a bad stored vehicle
        raise CheckpointError(f"checkpoint {path} has unreadable network, vehicle or metadata: {exc}") from exc
    if not isinstance(data.get("state_dict"), dict):
        raise CheckpointError(f"checkpoint {path} holds no state_dict")
    return data
