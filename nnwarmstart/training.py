"""Training of :class:`PlannerNet` with the paper's loss: config, in-memory data, loop, logs, checkpoints.

The loop is deliberately plain: Adam (paper: lr 5e-4, batch 128), one seeded permutation per epoch, a
checkpoint ``last.pt`` every ``checkpoint_every`` steps and at every epoch end (so a killed run loses
little and ``resume`` continues exactly where it stopped), ``best.pt`` by validation accuracy, a CSV
row and a redrawn learning-curve PNG per epoch. Validation accuracy is judged by a function passed in
(the command layer passes the exact checker of ``eval``; the core must not import it); without one, the
fast SDF judgement :func:`nnwarmstart.losses.feasible_by_sdf` is used.

Data parallel: started by ``torchrun --nproc_per_node N -m nnwarmstart train ...`` (``WORLD_SIZE > 1``
in the environment), :func:`train` joins the process group (gloo on CPU, NCCL on CUDA, one GPU per
local rank) and wraps the network in ``DistributedDataParallel``. Each rank trains on its
``DistributedSampler`` share (reshuffled per epoch with ``set_epoch``) with ``batch_size / N`` scenarios
per step, so a step still sees ``batch_size`` scenarios and the epochs match a single process; rank 0
alone loads the data first (and fills the cache), validates, logs and writes checkpoints, and its
time budget decides for every rank. ``--resume`` works as in one process (every rank reads ``last.pt``;
a run stopped inside an epoch resumes only with the same number of processes).

Hypotheses (issue 11): a network with ``network.hypotheses = K > 1`` is trained with
:func:`nnwarmstart.losses.hypothesis_loss` (winner-takes-all + score cross entropy, one forward pass for
all K); validation then reports the exact judge's accuracy on the best-scored hypothesis
(``val_accuracy``, which picks ``best.pt``) and on any of the K (``val_accuracy_any``). Fine-tuning:
``training.init_from`` names a checkpoint (read with ``weights_only``) whose weights start the run, see
:func:`init_from_checkpoint`; ``--resume`` continues from ``last.pt`` and ignores it.
"""

from __future__ import annotations

import csv
import math
import time
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping

import numpy as np
import torch

from .checkpoint import load_checkpoint, model_from_checkpoint, save_checkpoint
from .errors import CheckpointError, InputError, MapFileError, ShapeError
from .footprint import Vehicle
from .grid import LOCAL_SIZE
from .losses import LossConfig, feasible_by_sdf, hypothesis_loss, path_samples, planner_loss
from .network import NetConfig, PlannerNet

#: A validation judge: control points (B, N, 2) float64 CPU and the CPU batch -> feasible (B,) bool.
Judge = Callable[[torch.Tensor, Mapping[str, torch.Tensor]], torch.Tensor]

#: Quantisation step of the SDF kept in memory for training [m] (int8: -3.2 m to 3.175 m; the loss and
#: the network input only look at distances below about 2 m).
SDF_STEP = 0.025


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
    mid-epoch checkpoint interval (steps), wall-clock budget ``max_minutes`` (None = unlimited), torch
    CPU ``threads`` (None = torch's default), ``init_from``: a checkpoint whose weights start the run
    (fine-tuning, see :func:`init_from_checkpoint`; None = random initialisation) and ``init_noise``: the
    relative size of the perturbation that makes the copied hypothesis heads diverge, ``lr_schedule``:
    ``"constant"`` (the paper's) or ``"cosine"`` (the step size falls from ``lr`` to ``lr_min`` along a half
    cosine over all ``epochs``; a function of the global step, so a resumed run takes the same steps)."""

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
        if self.init_from is not None and not isinstance(self.init_from, str):
            raise InputError(f"init_from must be a checkpoint path or null, got {self.init_from!r}")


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
        return {"data": asdict(self.data), "network": asdict(self.network), "loss": asdict(self.loss),
                "training": asdict(self.training)}

    def with_overrides(self, **training: Any) -> "TrainConfig":
        """A copy with some ``training`` (or ``train_limit``/``val_limit`` data) settings replaced."""
        data = {k: training.pop(k) for k in ("train_limit", "val_limit") if k in training}
        return TrainConfig(DataConfig(**{**asdict(self.data), **data}), self.network, self.loss,
                           OptimConfig(**{**asdict(self.training), **training}))


# ---------------------------------------------------------------------------------------------- data
class PackedScenarios:
    """Scenarios held in memory for fast batching: occupancy bit-packed, SDF as int8 (``SDF_STEP`` m),
    goal (n, 3), kappa0 (n,), reference poses (n, R, 4), category (n,). About 18 kB per scenario."""

    def __init__(self, occupied: np.ndarray, sdf: Any, goal: Any, kappa0: Any, reference: Any,
                 category: Any | None = None) -> None:
        occ = np.asarray(occupied)
        n = occ.shape[0]
        if occ.shape != (n, LOCAL_SIZE, LOCAL_SIZE):
            raise ShapeError(f"occupied must be (n, {LOCAL_SIZE}, {LOCAL_SIZE}), got {occ.shape}")
        sdf_t = torch.as_tensor(np.asarray(sdf, dtype=np.float32))
        if tuple(sdf_t.shape) != occ.shape:
            raise ShapeError(f"sdf must have the shape of occupied {occ.shape}, got {tuple(sdf_t.shape)}")
        self.occupied = np.packbits(occ.reshape(n, -1) > 0, axis=1)
        self.sdf = torch.clamp(torch.round(sdf_t / SDF_STEP), -128, 127).to(torch.int8)
        self.goal = torch.as_tensor(np.asarray(goal, dtype=np.float32)).reshape(n, 3)
        self.kappa0 = torch.as_tensor(np.asarray(kappa0, dtype=np.float32)).reshape(n)
        self.reference = torch.as_tensor(np.asarray(reference, dtype=np.float32))
        if self.reference.ndim != 3 or self.reference.shape[0] != n or self.reference.shape[2] < 3:
            raise ShapeError(f"reference must be (n, R, >=3), got {tuple(self.reference.shape)}")
        self.category = torch.as_tensor(np.zeros(n, np.int64) if category is None else np.asarray(category, np.int64)).reshape(n)

    def __len__(self) -> int:
        return int(self.goal.shape[0])

    @classmethod
    def _from_parts(cls, occupied_packed: np.ndarray, sdf_q: Any, goal: Any, kappa0: Any, reference: Any,
                    category: Any) -> "PackedScenarios":
        out = object.__new__(cls)
        out.occupied = np.ascontiguousarray(occupied_packed, dtype=np.uint8)
        out.sdf = torch.as_tensor(np.asarray(sdf_q, dtype=np.int8))
        out.goal = torch.as_tensor(np.asarray(goal, dtype=np.float32))
        out.kappa0 = torch.as_tensor(np.asarray(kappa0, dtype=np.float32))
        out.reference = torch.as_tensor(np.asarray(reference, dtype=np.float32))
        out.category = torch.as_tensor(np.asarray(category, dtype=np.int64))
        n = out.goal.shape[0]
        if out.occupied.shape != (n, LOCAL_SIZE * LOCAL_SIZE // 8) or tuple(out.sdf.shape) != (n, LOCAL_SIZE, LOCAL_SIZE):
            raise ShapeError("packed scenario arrays have inconsistent shapes")
        return out

    def save(self, path: str | Path) -> Path:
        """Write the packed arrays (uncompressed ``.npz``, ~18 kB per scenario) for fast reloading."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + ".tmp.npz")
        np.savez(tmp, occupied=self.occupied, sdf=self.sdf.numpy(), goal=self.goal.numpy(), kappa0=self.kappa0.numpy(),
                 reference=self.reference.numpy(), category=self.category.numpy())
        tmp.replace(path)
        return path

    @classmethod
    def load(cls, path: str | Path) -> "PackedScenarios":
        """Read arrays written by :meth:`save`; a damaged file raises :class:`MapFileError`."""
        try:
            with np.load(path) as z:
                return cls._from_parts(z["occupied"], z["sdf"], z["goal"], z["kappa0"], z["reference"], z["category"])
        except (OSError, KeyError, ValueError, ShapeError) as exc:
            raise MapFileError(f"packed scenario cache {path} is unreadable: {exc}") from exc

    @classmethod
    def from_dataset(cls, dataset: Any, limit: int | None = None, progress: bool = True,
                     desc: str = "loading scenarios", index: Iterable[int] | None = None) -> "PackedScenarios":
        """Read the first ``limit`` items (or the items ``index``) of a dataset of dicts (the
        :class:`ScenarioDataset` contract)."""
        from tqdm import tqdm

        rows = list(range(len(dataset) if limit is None else min(int(limit), len(dataset)))) if index is None else list(index)
        n = len(rows)
        if n < 1:
            raise InputError("the dataset holds no scenarios")
        occ = np.empty((n, LOCAL_SIZE, LOCAL_SIZE), np.uint8)
        sdf = np.empty((n, LOCAL_SIZE, LOCAL_SIZE), np.float32)
        goal = np.empty((n, 3), np.float32)
        kappa0 = np.empty(n, np.float32)
        cat = np.zeros(n, np.int64)
        refs = []
        for i, row in enumerate(tqdm(rows, desc=desc, disable=not progress, leave=False)):
            item = dataset[row]
            occ[i] = np.asarray(item["occupied"])
            sdf[i] = np.asarray(item["sdf"])
            goal[i] = np.asarray(item["goal"])
            kappa0[i] = float(item["kappa0"])
            refs.append(np.asarray(item["reference"], np.float32))
            if "category" in item:
                cat[i] = int(item["category"])
        return cls(occ, sdf, goal, kappa0, np.stack(refs), cat)

    def batch(self, index: Any, device: str | torch.device = "cpu") -> dict[str, torch.Tensor]:
        """Scenarios ``index`` as a batch dict (occupied uint8, sdf float32 [m], goal, kappa0, reference, category)."""
        idx = torch.as_tensor(index, dtype=torch.long).reshape(-1)
        occ = np.unpackbits(self.occupied[idx.numpy()], axis=1, count=LOCAL_SIZE * LOCAL_SIZE)
        out = {
            "occupied": torch.from_numpy(occ.reshape(-1, LOCAL_SIZE, LOCAL_SIZE)),
            "sdf": self.sdf[idx].to(torch.float32) * SDF_STEP,
            "goal": self.goal[idx], "kappa0": self.kappa0[idx], "reference": self.reference[idx],
            "category": self.category[idx],
        }
        return {k: v.to(device) for k, v in out.items()}


def _pack_range(args: tuple[str, int, int]) -> tuple[np.ndarray, ...]:
    """Worker: items ``lo .. hi-1`` of a shard directory as packed arrays (occupancy bits, int8 SDF, ...)."""
    from .dataset import ScenarioDataset

    directory, lo, hi = args
    part = PackedScenarios.from_dataset(ScenarioDataset(directory), progress=False, index=range(lo, hi))
    return (part.occupied, part.sdf.numpy(), part.goal.numpy(), part.kappa0.numpy(), part.reference.numpy(),
            part.category.numpy())


def load_split(directory: str | Path, limit: int | None = None, progress: bool = True, workers: int = 2,
               cache_dir: str | Path | None = None) -> PackedScenarios:
    """A split from scenario shards (:class:`nnwarmstart.dataset.ScenarioDataset`) packed in memory.

    Computing every map's SDF dominates (about 5 ms per map here), so ``workers`` processes share the
    work, and with ``cache_dir`` the packed arrays are kept in ``cache_dir`` (keyed by the shards'
    manifest and ``limit``) and reloaded in seconds the next time (``--resume``, a second run)."""
    import hashlib
    import json
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    from tqdm import tqdm

    from .dataset import ScenarioDataset

    ds = ScenarioDataset(directory)
    n = len(ds) if limit is None else min(int(limit), len(ds))
    if n < 1:
        raise InputError(f"{directory} holds no scenarios")
    cache = None
    if cache_dir is not None:
        key = hashlib.sha256((json.dumps(ds.manifest, sort_keys=True, default=str) + f"|{n}|{SDF_STEP}").encode()).hexdigest()[:16]
        cache = Path(cache_dir) / f"{Path(directory).name}-{n}-{key}.npz"
        if cache.is_file():
            try:
                return PackedScenarios.load(cache)
            except MapFileError:
                cache.unlink()
    step = int(getattr(ds, "shard_size", 1000)) or 1000
    ranges = [(str(directory), lo, min(lo + step, n)) for lo in range(0, n, step)]
    bar = tqdm(total=n, desc=f"loading {directory}", disable=not progress, leave=False)
    parts = []
    if workers > 1 and len(ranges) > 1:
        # spawn, not fork: a forked child of a process whose torch/OpenMP threads already ran can deadlock
        with ProcessPoolExecutor(max_workers=int(workers), mp_context=multiprocessing.get_context("spawn")) as pool:
            for r, part in zip(ranges, pool.map(_pack_range, ranges)):
                parts.append(part)
                bar.update(r[2] - r[1])
    else:
        for r in ranges:
            parts.append(_pack_range(r))
            bar.update(r[2] - r[1])
    bar.close()
    data = PackedScenarios._from_parts(*(np.concatenate(arrays) for arrays in zip(*parts)))
    if cache is not None:
        data.save(cache)
    return data


# ---------------------------------------------------------------------------------------------- judging
def sdf_judge(ctrl: torch.Tensor, batch: Mapping[str, torch.Tensor]) -> torch.Tensor:
    """The default validation judge: :func:`feasible_by_sdf` on the batch's SDF."""
    return feasible_by_sdf(ctrl, batch["sdf"].to(ctrl.dtype))


@dataclass
class Evaluation:
    """Validation figures: mean loss and its terms, accuracy by the judge and by the SDF proxy, mean of
    the maximum |kappa| [1/m]; all of the best-scored hypothesis (the only one when K = 1). With K > 1:
    ``accuracy_any``: share of scenarios where some hypothesis is feasible by the judge, ``score_loss``:
    mean score cross entropy (0 for K = 1, where ``accuracy_any == accuracy``)."""

    loss: float
    accuracy: float
    accuracy_sdf: float
    mean_max_kappa: float
    curv: float
    coll: float
    sdf: float
    accuracy_any: float = math.nan
    score_loss: float = 0.0


def _any_feasible(judge: Judge, ctrl: torch.Tensor, batch: Mapping[str, torch.Tensor], best: torch.Tensor,
                  best_ok: torch.Tensor) -> torch.Tensor:
    """(B,) bool: some hypothesis of ``ctrl`` (B, K, N, 2) passes ``judge``. Only scenarios whose
    best-scored hypothesis ``best`` failed (``best_ok`` False) have their other hypotheses judged."""
    out = best_ok.clone()
    todo = (~best_ok).nonzero(as_tuple=True)[0]
    k = ctrl.shape[1]
    if len(todo) == 0 or k == 1:
        return out
    rows, cols = [], []
    for i in todo.tolist():
        for j in range(k):
            if j != int(best[i]):
                rows.append(i)
                cols.append(j)
    r, c = torch.tensor(rows), torch.tensor(cols)
    sub = {key: value[r] for key, value in batch.items()}
    ok = judge(ctrl[r, c], sub)
    out[r[ok]] = True
    return out


def evaluate_model(model: PlannerNet, data: PackedScenarios, loss_cfg: LossConfig, judge: Judge | None = None,
                   device: str | torch.device = "cpu", batch_size: int = 256, vehicle: Vehicle | None = None) -> Evaluation:
    """Loss terms and accuracy of ``model`` on ``data`` (no gradient)."""
    was_training = model.training
    model.eval()
    sums = dict(loss=0.0, ok=0.0, ok_sdf=0.0, kmax=0.0, curv=0.0, coll=0.0, sdf=0.0, any=0.0, score=0.0)
    n = len(data)
    with torch.no_grad():
        for lo in range(0, n, batch_size):
            batch = data.batch(torch.arange(lo, min(lo + batch_size, n)), device)
            phi_all, logits = model(batch, hypotheses=True)
            best = logits.argmax(1)
            rows = torch.arange(len(best), device=best.device)
            phi = phi_all[rows, best]
            ctrl = model.control_points(batch, phi)
            terms = planner_loss(ctrl, batch["sdf"], batch["reference"], vehicle, loss_cfg)
            sums["loss"] += float(terms.total.sum())
            sums["curv"] += float(terms.curv.sum())
            sums["coll"] += float(terms.coll.sum())
            sums["sdf"] += float(terms.sdf.sum())
            c64 = model.control_points(batch, phi.double()).cpu()
            cpu = {k: v.cpu() for k, v in batch.items()}
            by_sdf = sdf_judge(c64, cpu)
            sums["ok_sdf"] += float(by_sdf.sum())
            ok = judge(c64, cpu) if judge is not None else by_sdf
            sums["ok"] += float(ok.sum())
            sums["kmax"] += float(path_samples(c64, loss_cfg.samples)[1].abs().amax(-1).sum())
            if phi_all.shape[1] > 1:
                all64 = model.hypothesis_control_points(batch, phi_all.double()).cpu()
                sums["any"] += float(_any_feasible(judge or sdf_judge, all64, cpu, best.cpu(), ok.cpu()).sum())
                h = hypothesis_loss(model.hypothesis_control_points(batch, phi_all), logits, batch["sdf"],
                                    batch["reference"], vehicle, loss_cfg)
                sums["score"] += float(h.score.sum())
            else:
                sums["any"] += float(ok.sum())
    model.train(was_training)
    return Evaluation(sums["loss"] / n, sums["ok"] / n, sums["ok_sdf"] / n, sums["kmax"] / n,
                      sums["curv"] / n, sums["coll"] / n, sums["sdf"] / n, sums["any"] / n, sums["score"] / n)


# ---------------------------------------------------------------------------------------------- fine-tuning
#: Head start of hypothesis 0's score logit when a K-network starts from a K = 1 checkpoint.
INIT_SCORE_LEAD = 3.0


def init_from_checkpoint(model: PlannerNet, path: str | Path, seed: int = 0, noise: float = 0.1) -> PlannerNet:
    """``model`` with its weights started from the checkpoint ``path`` (loaded with ``weights_only``).

    The stored network must have ``model``'s architecture except for the number of hypotheses. Same K:
    every weight is copied. A K = 1 checkpoint into a K-network: the encoders and the head's hidden
    layers are copied; the head's last layer is the stored one repeated K times, hypothesis 0 exactly
    (so the best of K starts at least as good as the stored network) and hypotheses 1..K-1 with seeded
    Gaussian perturbations (weights: ``noise`` times the stored layer's weight standard deviation;
    biases: ``noise`` in pre-tanh units) so that they diverge under the winner-takes-all loss; the score
    head keeps its fresh initialisation except that hypothesis 0's logit starts ``INIT_SCORE_LEAD``
    higher, so the best-scored hypothesis is the stored network's path until the scores have learned
    otherwise (measured on 200 validation scenarios: without the lead, the untrained score picked a
    perturbed head and the best-scored accuracy fell from the stored network's ~94 % to 70 % in the first
    epoch). A K_src-hypothesis checkpoint into a K-network where K is a multiple of K_src (4 into 8, for
    the K ablation): the head's last layer and the score head are the stored ones repeated K / K_src
    times, the first K_src exactly and the copies perturbed as above, with the copies' score logits
    ``INIT_SCORE_LEAD`` lower, so the stored ranking holds until the scores have learned otherwise.
    Anything else raises :class:`CheckpointError`. The returned network plans for the checkpoint's vehicle."""
    from .bspline import n_outputs

    data = load_checkpoint(path)
    source = model_from_checkpoint(data, path)
    mine, theirs = asdict(model.config), asdict(source.config)
    diff = {k: (theirs[k], v) for k, v in mine.items() if k != "hypotheses" and theirs[k] != v}
    if diff:
        raise CheckpointError(f"init_from {path}: its network differs from the configured one in "
                              + ", ".join(f"{k} (stored {a!r}, configured {b!r})" for k, (a, b) in diff.items()))
    k_src, k = source.hypotheses, model.hypotheses
    if k % k_src:
        raise CheckpointError(f"init_from {path}: a network with {k_src} hypotheses can start one with a multiple "
                              f"of {k_src} hypotheses (or any K from one hypothesis), not {k}")
    model.vehicle = source.vehicle
    if k_src == k:
        model.load_state_dict(source.state_dict(), strict=True)
        return model
    last = f"head.{len(model.head) - 1}."
    copied = {name: value for name, value in source.state_dict().items()
              if not (name.startswith(last) or name.startswith("score_head."))}
    missing = model.load_state_dict(copied, strict=False)
    unexpected_missing = [m for m in missing.missing_keys if not (m.startswith(last) or m.startswith("score_head."))]
    if missing.unexpected_keys or unexpected_missing:
        raise CheckpointError(f"init_from {path}: weights do not fit ({missing.unexpected_keys + unexpected_missing})")
    gen = torch.Generator().manual_seed(int(seed) * 7919 + 17)
    w, b = source.head[-1].weight.detach(), source.head[-1].bias.detach()
    n = n_outputs(model.depth) * k_src  # outputs of the stored hypotheses, kept exactly
    reps = k // k_src
    with torch.no_grad():
        weight = w.repeat(reps, 1)
        bias = b.repeat(reps)
        weight[n:] += noise * float(w.std()) * torch.randn(weight[n:].shape, generator=gen)
        bias[n:] += noise * torch.randn(bias[n:].shape, generator=gen)
        model.head[-1].weight.copy_(weight)
        model.head[-1].bias.copy_(bias)
        if source.score_head is None:
            model.score_head.bias[0] += INIT_SCORE_LEAD
        else:
            model.score_head.weight.copy_(source.score_head.weight.detach().repeat(reps, 1))
            model.score_head.bias.copy_(source.score_head.bias.detach().repeat(reps))
            model.score_head.bias[k_src:] -= INIT_SCORE_LEAD
    return model


# ---------------------------------------------------------------------------------------------- logs
HISTORY_FIELDS = ["epoch", "step", "train_loss", "val_loss", "val_accuracy", "val_accuracy_any", "val_accuracy_sdf",
                  "val_mean_max_kappa", "val_curv", "val_coll", "val_sdf", "val_score_loss", "epoch_seconds",
                  "elapsed_seconds", "samples_per_s"]


def write_history(rows: Iterable[Mapping[str, Any]], out_dir: Path) -> None:
    """Rewrite ``history.csv`` and ``learning_curve.png`` from all rows so far."""
    rows = list(rows)
    with open(out_dir / "history.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, HISTORY_FIELDS)
        writer.writeheader()
        writer.writerows({k: r.get(k) for k in HISTORY_FIELDS} for r in rows)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ep = [r["epoch"] for r in rows]
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4))
    ax1.plot(ep, [r["train_loss"] for r in rows], "o-", label="train")
    ax1.plot(ep, [r["val_loss"] for r in rows], "s-", label="validation")
    ax1.set_yscale("log")
    ax1.set_xlabel("epoch")
    ax1.set_ylabel("mean loss")
    ax1.legend()
    ax2.plot(ep, [100 * r["val_accuracy"] for r in rows], "o-", label="judge (docs/design.md §7)")
    if any(r.get("val_accuracy_any") not in (None, r["val_accuracy"]) for r in rows):
        ax2.plot(ep, [100 * (r.get("val_accuracy_any") or math.nan) for r in rows], "^-", label="judge, any hypothesis")
    ax2.plot(ep, [100 * r["val_accuracy_sdf"] for r in rows], "--", label="SDF proxy")
    ax2.set_xlabel("epoch")
    ax2.set_ylabel("validation accuracy [%]")
    ax2.set_ylim(0, 100)
    ax2.grid(alpha=0.3)
    ax2.legend()
    fig.tight_layout()
    fig.savefig(out_dir / "learning_curve.png", dpi=110)
    plt.close(fig)


# ---------------------------------------------------------------------------------------------- loop
@dataclass
class TrainResult:
    """Outcome of :func:`train`: per-epoch ``history`` rows, the best validation accuracy and where the
    checkpoints are; ``finished`` is False when the time budget stopped the run early."""

    history: list[dict[str, Any]]
    best_accuracy: float
    best_path: Path
    last_path: Path
    finished: bool


#: Defaults of settings added after the first checkpoints: a run stored without them ran with these.
_ADDED_DEFAULTS = {"network": asdict(NetConfig()), "loss": asdict(LossConfig()), "training": asdict(OptimConfig())}


def _resumable(stored: Mapping[str, Any], current: Mapping[str, Any]) -> list[str]:
    """Settings that must not change between a run and its resumption (epochs and budget may; a setting
    the stored run predates counts as its default)."""
    diffs = []
    for section in ("data", "network", "loss", "training"):
        a, b = stored.get(section, {}), current[section]
        for key, value in b.items():
            if section == "training" and key in ("epochs", "max_minutes", "checkpoint_every", "threads"):
                continue
            if key not in a and value == _ADDED_DEFAULTS.get(section, {}).get(key, object()):
                continue
            if a.get(key) != value:
                diffs.append(f"{section}.{key}: stored {a.get(key)!r}, now {value!r}")
    return diffs


class _Group:
    """This process's place in a data-parallel run (``rank 0 of 1`` without one)."""

    def __init__(self, device: str) -> None:
        import os

        self.world = int(os.environ.get("WORLD_SIZE", "1"))
        self.rank = int(os.environ.get("RANK", "0"))
        self.device = device
        self.owned = False
        if self.world > 1:
            import torch.distributed as dist

            cuda = str(device).startswith("cuda")
            if cuda:
                self.device = f"cuda:{int(os.environ.get('LOCAL_RANK', '0'))}"
                torch.cuda.set_device(self.device)
            if not dist.is_initialized():
                dist.init_process_group("nccl" if cuda else "gloo")
                self.owned = True

    @property
    def main(self) -> bool:
        return self.rank == 0

    def barrier(self) -> None:
        if self.world > 1:
            import torch.distributed as dist

            dist.barrier()

    def agree(self, loss: torch.Tensor, stop: bool) -> tuple[bool, float, bool]:
        """Every rank's view of one step: (all losses finite, mean loss, rank 0 asks to stop)."""
        finite = bool(torch.isfinite(loss))
        if self.world == 1:
            return finite, loss.item() if finite else math.nan, stop
        import torch.distributed as dist

        flags = torch.tensor([loss.item() if finite else 0.0, 0.0 if finite else 1.0, 1.0 if stop and self.main else 0.0],
                             dtype=torch.float64, device=self.device)
        dist.all_reduce(flags)
        return bool(flags[1] == 0), float(flags[0]) / self.world, bool(flags[2] > 0)

    def close(self) -> None:
        if self.owned:
            import torch.distributed as dist

            dist.destroy_process_group()


def train(config: TrainConfig, out_dir: str | Path, device: str = "cpu", resume: bool = False,
          judge: Judge | None = None, train_data: PackedScenarios | None = None,
          val_data: PackedScenarios | None = None, progress: bool = True, judge_name: str = "sdf") -> TrainResult:
    """Train a :class:`PlannerNet` as ``config`` says, writing checkpoints and logs to ``out_dir``.

    ``train_data``/``val_data`` default to the shards named in ``config.data``. ``resume`` continues from
    ``out_dir/last.pt`` (its settings must match, else :class:`CheckpointError`). Under ``torchrun``
    it trains data-parallel (see the module docstring); only rank 0 writes to ``out_dir``."""
    out = Path(out_dir)
    if device not in ("cpu", "cuda") and not str(device).startswith("cuda:"):
        raise InputError(f"device must be 'cpu' or 'cuda', got {device!r}")
    if str(device).startswith("cuda") and not torch.cuda.is_available():
        raise InputError("--device cuda was asked for, but torch sees no CUDA device")
    group = _Group(device)
    try:
        return _train(config, out, group, resume, judge, train_data, val_data, progress and group.main, judge_name)
    finally:
        group.close()


def _train(config: TrainConfig, out: Path, group: _Group, resume: bool, judge: Judge | None,
           train_data: PackedScenarios | None, val_data: PackedScenarios | None, progress: bool,
           judge_name: str) -> TrainResult:
    from tqdm import tqdm

    device = group.device
    opt_cfg = config.training
    if group.main:
        out.mkdir(parents=True, exist_ok=True)
    if group.world > 1 and opt_cfg.batch_size % group.world:
        raise InputError(f"batch_size {opt_cfg.batch_size} must be a multiple of the {group.world} processes")
    if opt_cfg.threads:
        torch.set_num_threads(int(opt_cfg.threads))
    torch.manual_seed(opt_cfg.seed)
    np.random.seed(opt_cfg.seed)
    cfg_dict = config.to_dict()
    last_path, best_path = out / "last.pt", out / "best.pt"

    model = PlannerNet.from_config(config.network).to(device)
    if opt_cfg.init_from is not None and not (resume and last_path.exists()):
        model = init_from_checkpoint(model, opt_cfg.init_from, opt_cfg.seed, opt_cfg.init_noise).to(device)
    optimizer = torch.optim.Adam(model.parameters(), lr=opt_cfg.lr)
    state = {"epoch": 0, "step_in_epoch": 0, "global_step": 0, "best_accuracy": -1.0, "history": [],
             "running_loss": 0.0, "running_count": 0, "elapsed": 0.0}
    if resume and last_path.exists():
        data = load_checkpoint(last_path)
        diffs = _resumable(data["meta"].get("config", {}), cfg_dict)
        if diffs:
            raise CheckpointError(f"cannot resume {last_path}: the config changed ({'; '.join(diffs)})")
        model = model_from_checkpoint(data, last_path, device, expect=asdict(config.network)).train()
        optimizer = torch.optim.Adam(model.parameters(), lr=opt_cfg.lr)
        try:
            optimizer.load_state_dict(data["optimizer"])
        except (KeyError, ValueError) as exc:
            raise CheckpointError(f"{last_path} holds no usable optimizer state: {exc}") from exc
        state.update(data["meta"]["state"])
        stored_world = int(data["meta"].get("world_size", 1))
        if state["step_in_epoch"] and stored_world != group.world:
            raise CheckpointError(f"cannot resume {last_path} inside an epoch with {group.world} processes: it was "
                                  f"written by {stored_world}")
    elif resume:
        raise CheckpointError(f"--resume: no checkpoint {last_path} to resume from")
    model.train()

    t_load = time.perf_counter()
    for turn in (True, False) if config.data.cache_dir is not None else (None,):
        # with a cache, rank 0 packs the data first and the other ranks then read its cache
        if turn is None or turn == group.main:
            if train_data is None:
                train_data = load_split(config.data.train, config.data.train_limit, progress, config.data.workers,
                                        config.data.cache_dir)
            elif config.data.train_limit is not None and len(train_data) > config.data.train_limit:
                train_data = _subset(train_data, config.data.train_limit)
            if val_data is None:
                val_data = load_split(config.data.val, config.data.val_limit, progress, config.data.workers,
                                      config.data.cache_dir)
            elif config.data.val_limit is not None and len(val_data) > config.data.val_limit:
                val_data = _subset(val_data, config.data.val_limit)
        if turn:
            group.barrier()
    load_seconds = time.perf_counter() - t_load
    if progress:
        tqdm.write(f"data: {len(train_data)} training and {len(val_data)} validation scenarios ready in {load_seconds:.0f} s")
    vehicle = model.vehicle
    n = len(train_data)
    budget = math.inf if opt_cfg.max_minutes is None else 60.0 * opt_cfg.max_minutes
    t_start = time.perf_counter()
    elapsed0 = float(state["elapsed"])

    def meta() -> dict[str, Any]:
        state["elapsed"] = elapsed0 + time.perf_counter() - t_start
        return {"config": cfg_dict, "state": state, "device": str(device), "judge": judge_name, "world_size": group.world,
                "n_parameters": model.n_parameters, "train_size": n, "val_size": len(val_data),
                "data_seconds": round(load_seconds, 1)}

    def save_last() -> None:
        if group.main:
            save_checkpoint(last_path, model, meta(), optimizer)

    def end_epoch(epoch_value: float, epoch_seconds: float) -> None:
        if not group.main:
            group.barrier()  # wait for rank 0's validation and checkpoints
            return
        ev = evaluate_model(model, val_data, config.loss, judge, device, vehicle=vehicle)
        model.train()
        row = {"epoch": round(epoch_value, 3), "step": state["global_step"],
               "train_loss": state["running_loss"] / max(state["running_count"], 1),
               "val_loss": ev.loss, "val_accuracy": ev.accuracy, "val_accuracy_any": ev.accuracy_any,
               "val_accuracy_sdf": ev.accuracy_sdf, "val_mean_max_kappa": ev.mean_max_kappa, "val_curv": ev.curv,
               "val_coll": ev.coll, "val_sdf": ev.sdf, "val_score_loss": ev.score_loss,
               "epoch_seconds": round(epoch_seconds, 2), "elapsed_seconds": round(elapsed0 + time.perf_counter() - t_start, 2),
               "samples_per_s": round(state.pop("epoch_samples", 0) / max(epoch_seconds, 1e-9), 1)}
        state["history"].append(row)
        write_history(state["history"], out)
        if ev.accuracy > state["best_accuracy"]:
            state["best_accuracy"] = ev.accuracy
            save_checkpoint(best_path, model, {**meta(), "metrics": row})
        if progress:
            tqdm.write(f"epoch {row['epoch']}: train loss {row['train_loss']:.4g}, val loss {ev.loss:.4g}, "
                       f"val accuracy {100 * ev.accuracy:.1f}% ({judge_name}"
                       + (f"; any of {model.hypotheses}: {100 * ev.accuracy_any:.1f}%" if model.hypotheses > 1 else "")
                       + f"), SDF proxy {100 * ev.accuracy_sdf:.1f}%, "
                       f"mean max kappa {ev.mean_max_kappa:.3f}, {epoch_seconds:.0f} s")
        group.barrier()

    if group.world > 1:
        from torch.nn.parallel import DistributedDataParallel
        from torch.utils.data.distributed import DistributedSampler

        forward = DistributedDataParallel(model, device_ids=[device] if str(device).startswith("cuda") else None)
        sampler = DistributedSampler(range(n), num_replicas=group.world, rank=group.rank, shuffle=True,
                                     seed=opt_cfg.seed)
    else:
        forward, sampler = model, None

    finished = True
    for epoch in range(int(state["epoch"]), opt_cfg.epochs):
        if sampler is None:
            gen = torch.Generator().manual_seed(opt_cfg.seed * 100_003 + epoch)
            batches = torch.randperm(n, generator=gen).split(opt_cfg.batch_size)
        else:
            sampler.set_epoch(epoch)
            batches = torch.tensor(list(sampler)).split(opt_cfg.batch_size // group.world)
        t_epoch = time.perf_counter()
        state["epoch_samples"] = 0  # training throughput of this epoch (this process's steps, all ranks)
        bar = tqdm(range(int(state["step_in_epoch"]), len(batches)), desc=f"epoch {epoch + 1}/{opt_cfg.epochs}",
                   disable=not progress, leave=False, initial=int(state["step_in_epoch"]), total=len(batches))
        stopped = False
        for k in bar:
            batch = train_data.batch(batches[k], device)
            if model.hypotheses > 1:
                phi, logits = forward(batch, hypotheses=True)
                ctrl = model.hypothesis_control_points(batch, phi)
                loss = hypothesis_loss(ctrl, logits, batch["sdf"], batch["reference"], vehicle, config.loss).total.mean()
            else:
                ctrl = model.control_points(batch, forward(batch))
                loss = planner_loss(ctrl, batch["sdf"], batch["reference"], vehicle, config.loss).total.mean()
            optimizer.zero_grad(set_to_none=True)
            # every rank takes the same decisions (a step all ranks skip together; rank 0's clock)
            finite, mean_loss, stop = group.agree(loss.detach(), time.perf_counter() - t_start > budget)
            if finite:
                for param_group in optimizer.param_groups:
                    param_group["lr"] = opt_cfg.lr_at(state["global_step"], opt_cfg.epochs * len(batches))
                loss.backward()
                torch.nn.utils.clip_grad_norm_(model.parameters(), opt_cfg.grad_clip)
                optimizer.step()
                state["running_loss"] += mean_loss
                state["running_count"] += 1
            state["epoch_samples"] += len(batches[k]) * group.world
            state["global_step"] += 1
            state["step_in_epoch"] = k + 1
            bar.set_postfix(loss=f"{state['running_loss'] / max(state['running_count'], 1):.3g}")
            if (k + 1) % opt_cfg.checkpoint_every == 0:
                save_last()
            if stop:
                stopped = True
                break
        bar.close()
        if stopped and state["step_in_epoch"] < len(batches):
            end_epoch(epoch + state["step_in_epoch"] / len(batches), time.perf_counter() - t_epoch)
            state["history"][-1]["partial"] = True
            save_last()
            finished = False
            break
        state.update(epoch=epoch + 1, step_in_epoch=0)
        end_epoch(epoch + 1, time.perf_counter() - t_epoch)
        state.update(running_loss=0.0, running_count=0)
        save_last()
        if stopped:
            finished = epoch + 1 >= opt_cfg.epochs
            break
    return TrainResult(state["history"], float(state["best_accuracy"]), best_path, last_path, finished)


def _subset(data: PackedScenarios, limit: int) -> PackedScenarios:
    sub = object.__new__(PackedScenarios)
    sub.occupied = data.occupied[:limit]
    for name in ("sdf", "goal", "kappa0", "reference", "category"):
        setattr(sub, name, getattr(data, name)[:limit])
    return sub
