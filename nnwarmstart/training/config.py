"""A training run's settings, as read from a YAML file: sections ``data``, ``network``, ``loss``, ``training``."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any, Mapping

from ..errors import InputError, MapFileError
from ..losses import LossConfig
from ..network import NetConfig


@dataclass(frozen=True)
class DataConfig:
    """Where the scenario shards are and how many to use (``None`` = all); ``workers`` processes pack them
    (the SDF of every map is computed once); ``cache_dir`` keeps the packed arrays for the next run
    (``None`` = no cache)."""

    train: str = "data/train"
    val: str = "data/val"
    train_limit: int | None = None
    val_limit: int | None = 1000
    workers: int = 2
    cache_dir: str | None = "data/cache"


@dataclass(frozen=True)
class OptimConfig:
    """Optimisation settings: ``seed``, ``epochs``, ``batch_size``, Adam ``lr``, gradient-norm clip,
    mid-epoch checkpoint interval (steps), wall-clock budget ``max_minutes`` (None = unlimited; it counts
    every part of a resumed run), torch CPU ``threads`` (None = torch's default), ``init_from``: a
    checkpoint whose weights start the run (fine-tuning, see :func:`init_from_checkpoint`; None = random initialisation) and ``init_noise``: the
    relative size of the perturbation that makes the copied hypothesis heads diverge, ``lr_schedule``:
    ``"constant"`` (the paper's) or ``"cosine"`` (the step size falls from ``lr`` to ``lr_min`` along a half
    cosine over all ``epochs``; a function of the global step, so a resumed run takes the same steps),
    ``mirror``: the share of each batch mirrored across the car's axis (a left turn becomes a right one,
    :func:`nnwarmstart.training.data.mirror_batch`; drawn per step from the seed and the step, so a resumed
    run mirrors the same scenarios; 0 = off, the recipe of the bundled stages 1-4), ``anchor``: the weight
    of a term that keeps the hypotheses near those of the ``init_from`` network (its tree outputs, mean
    squared difference over the K hypotheses) on the scenarios of every category but those of
    ``anchor_skip`` and never on mirrored ones, so that fine-tuning on new kinds of scenes does not move what
    the network already did well (learning without forgetting, Li and Hoiem 2016; 0 = off).
    ``anchor_skip``: category names (:data:`nnwarmstart.scenarios.scenario.CATEGORY_NAMES`) left free.
    ``freeze_init``: hold every weight of the ``init_from`` network's own units fixed
    (:func:`nnwarmstart.training.finetune.frozen_entries`), so that its hypotheses and scores stay exactly
    as they were and only the units and hypotheses that a larger ``hidden`` or K adds learn.
    ``freeze_from``: with ``freeze_init``, the checkpoint whose units are held fixed instead of
    ``init_from``'s (a smaller network that ``init_from`` grew from: a later stage keeps training the units
    an earlier one added while the first network's stay as they were; None = ``init_from``)."""

    seed: int = 0
    epochs: int = 20
    batch_size: int = 128
    lr: float = 5e-4
    grad_clip: float = 10.0
    checkpoint_every: int = 200
    max_minutes: float | None = None
    threads: int | None = None
    init_from: str | None = None
    init_noise: float = 0.1
    lr_schedule: str = "constant"
    lr_min: float = 0.0
    mirror: float = 0.0
    anchor: float = 0.0
    anchor_skip: tuple[str, ...] = ()
    freeze_init: bool = False
    freeze_from: str | None = None

    def lr_at(self, step: int, total_steps: int) -> float:
        """The step size of optimiser step ``step`` (0-based) of a run of ``total_steps`` steps."""
        if self.lr_schedule == "constant" or total_steps <= 1:
            return self.lr
        frac = min(max(step / (total_steps - 1), 0.0), 1.0)
        return self.lr_min + (self.lr - self.lr_min) * 0.5 * (1.0 + math.cos(math.pi * frac))

    def __post_init__(self) -> None:
        if self.epochs < 1 or self.batch_size < 1 or self.checkpoint_every < 1:
            raise InputError("epochs, batch_size and checkpoint_every must be >= 1")
        if not (self.lr > 0 and self.grad_clip > 0):
            raise InputError("lr and grad_clip must be positive")
        if self.max_minutes is not None and not self.max_minutes > 0:
            raise InputError(f"max_minutes must be positive, got {self.max_minutes}")
        if not (math.isfinite(self.init_noise) and self.init_noise >= 0):
            raise InputError(f"init_noise must be finite and >= 0, got {self.init_noise}")
        if self.lr_schedule not in ("constant", "cosine"):
            raise InputError(f"lr_schedule must be 'constant' or 'cosine', got {self.lr_schedule!r}")
        if not (math.isfinite(self.lr_min) and 0 <= self.lr_min <= self.lr):
            raise InputError(f"lr_min must be in [0, lr], got {self.lr_min}")
        if isinstance(self.mirror, bool) or not (isinstance(self.mirror, (int, float)) and 0.0 <= float(self.mirror) <= 1.0):
            raise InputError(f"mirror must be a share in [0, 1], got {self.mirror!r}")
        if self.init_from is not None and not isinstance(self.init_from, str):
            raise InputError(f"init_from must be a checkpoint path or null, got {self.init_from!r}")
        if isinstance(self.anchor, bool) or not (isinstance(self.anchor, (int, float)) and math.isfinite(self.anchor)
                                                 and self.anchor >= 0):
            raise InputError(f"anchor must be a finite weight >= 0, got {self.anchor!r}")
        if self.anchor > 0 and self.init_from is None:
            raise InputError("anchor keeps the network near its init_from network: set training.init_from")
        if isinstance(self.anchor_skip, str) or not all(isinstance(c, str) for c in self.anchor_skip):
            raise InputError(f"anchor_skip must be a list of category names, got {self.anchor_skip!r}")
        from ..scenarios.scenario import CATEGORY_NAMES

        unknown = [c for c in self.anchor_skip if c not in CATEGORY_NAMES]
        if unknown:
            raise InputError(f"anchor_skip names unknown categories {unknown}; known: {list(CATEGORY_NAMES)}")
        object.__setattr__(self, "anchor_skip", tuple(self.anchor_skip))
        if not isinstance(self.freeze_init, bool):
            raise InputError(f"freeze_init must be true or false, got {self.freeze_init!r}")
        if self.freeze_init and self.init_from is None:
            raise InputError("freeze_init holds the init_from network's weights: set training.init_from")
        if self.freeze_from is not None:
            if not isinstance(self.freeze_from, str):
                raise InputError(f"freeze_from must be a checkpoint path or null, got {self.freeze_from!r}")
            if not self.freeze_init:
                raise InputError("freeze_from names the network freeze_init holds fixed: set training.freeze_init")


def _section(cls: type, values: Any, name: str) -> Any:
    if values is None:
        return cls()
    if not isinstance(values, Mapping):
        raise InputError(f"config section '{name}' must be a mapping, got {type(values).__name__}")
    known = {f.name for f in fields(cls)}
    unknown = set(values) - known
    if unknown:
        raise InputError(f"unknown setting(s) {sorted(unknown)} in section '{name}'; known: {sorted(known)}")
    try:
        return cls(**dict(values))
    except TypeError as exc:
        raise InputError(f"bad section '{name}': {exc}") from exc


@dataclass(frozen=True)
class TrainConfig:
    """A whole training run, as read from a YAML file with sections ``data``, ``network``, ``loss``, ``training``."""

    data: DataConfig = field(default_factory=DataConfig)
    network: NetConfig = field(default_factory=NetConfig)
    loss: LossConfig = field(default_factory=LossConfig)
    training: OptimConfig = field(default_factory=OptimConfig)

    @classmethod
    def from_dict(cls, values: Mapping[str, Any]) -> "TrainConfig":
        unknown = set(values) - {"data", "network", "loss", "training"}
        if unknown:
            raise InputError(f"unknown config section(s) {sorted(unknown)}; known: data, network, loss, training")
        return cls(_section(DataConfig, values.get("data"), "data"), _section(NetConfig, values.get("network"), "network"),
                   _section(LossConfig, values.get("loss"), "loss"), _section(OptimConfig, values.get("training"), "training"))

    @classmethod
    def load(cls, path: str | Path) -> "TrainConfig":
        """Read a YAML config; a missing or malformed file raises :class:`MapFileError`/:class:`InputError`."""
        import yaml

        path = Path(path)
        try:
            values = yaml.safe_load(path.read_text())
        except OSError as exc:
            raise MapFileError(f"cannot read training config {path}: {exc}") from exc
        except yaml.YAMLError as exc:
            raise InputError(f"training config {path} is not valid YAML: {exc}") from exc
        if not isinstance(values, Mapping):
            raise InputError(f"training config {path} must hold a mapping of sections")
        return cls.from_dict(values)

    def to_dict(self) -> dict[str, Any]:
        training = asdict(self.training)
        training["anchor_skip"] = list(training["anchor_skip"])  # as YAML and the checkpoints store it
        return {"data": asdict(self.data), "network": asdict(self.network), "loss": asdict(self.loss),
                "training": training}

    def with_overrides(self, **training: Any) -> "TrainConfig":
        """A copy with some ``training`` (or ``train_limit``/``val_limit`` data) settings replaced."""
        data = {k: training.pop(k) for k in ("train_limit", "val_limit") if k in training}
        return TrainConfig(DataConfig(**{**asdict(self.data), **data}), self.network, self.loss,
                           OptimConfig(**{**asdict(self.training), **training}))
