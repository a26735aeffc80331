"""Planner checkpoints: plain tensors and JSON metadata, loaded with ``torch.load(weights_only=True)``.

A checkpoint is a dict ``{"format", "format_version", "network" (JSON of NetConfig), "vehicle" (JSON of
the :class:`~nnwarmstart.footprint.Vehicle` the network was trained for), "meta" (JSON: training config,
epoch, metrics, software versions), "state_dict", and optionally "optimizer" and "rng"}``. Nothing in
it needs pickle's arbitrary code execution; anything else (a corrupt file, another format, weights that
do not fit the stated architecture) raises :class:`CheckpointError`.

The names live in two layers, read bottom-up: the file format (:mod:`nnwarmstart.checkpoint_format`:
save, load, validate) and the network it describes (:mod:`nnwarmstart.network`: ``load_model``,
``model_from_checkpoint``). This module gathers both. :func:`require_same_vehicle` is the one check
:class:`nnwarmstart.Planner` applies to its network, refiner and checker.
"""

from __future__ import annotations

from .checkpoint_format import (  # noqa: F401 (re-exported)
    FORMAT,
    FORMAT_VERSION,
    load_checkpoint,
    save_checkpoint,
    software_versions,
    vehicle_from_dict,
)
from .footprint import Vehicle, require_same_vehicle, same_vehicle  # noqa: F401 (re-exported)
from .network import load_model, model_from_checkpoint  # noqa: F401 (re-exported)

__all__ = ["FORMAT", "FORMAT_VERSION", "Vehicle", "load_checkpoint", "load_model", "model_from_checkpoint",
           "require_same_vehicle", "same_vehicle", "save_checkpoint", "software_versions", "vehicle_from_dict"]
