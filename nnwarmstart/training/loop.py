"""The training loop: Adam, one seeded permutation per epoch, checkpoints, resumption, data parallelism
(see :mod:`nnwarmstart.training`)."""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import torch

from ..checkpoint_format import load_checkpoint, save_checkpoint
from ..errors import CheckpointError, InputError
from ..losses import hypothesis_loss, planner_loss
from ..network import PlannerNet, load_model, model_from_checkpoint
from ..scenarios.scenario import CATEGORY_NAMES
from .config import OptimConfig, TrainConfig
from .data import PackedScenarios, _subset, load_split, mirror_batch
from .finetune import freeze_entries, frozen_entries, init_from_checkpoint
from .history import write_history
from .validation import Judge, evaluate_model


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
_ADDED_DEFAULTS = {k: v for k, v in TrainConfig().to_dict().items() if k != "data"}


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


class _Anchor:
    """The ``training.anchor`` term: ``anchor`` times the mean squared difference between the tree outputs
    of the trained network's hypotheses and those of its ``init_from`` network (frozen), on the batch's
    scenarios outside ``anchor_skip`` that were not mirrored (the first K of the stored network's
    hypotheses where the trained one has more)."""

    def __init__(self, cfg: OptimConfig, device: str) -> None:
        self.weight = float(cfg.anchor)
        self.teacher = load_model(cfg.init_from, device=device)
        for p in self.teacher.parameters():
            p.requires_grad_(False)
        self.skip = torch.tensor([CATEGORY_NAMES.index(c) for c in cfg.anchor_skip], dtype=torch.long)

    def __call__(self, batch: Mapping[str, torch.Tensor], phi: torch.Tensor, mirrored: torch.Tensor) -> torch.Tensor:
        keep = ~mirrored.to(phi.device) & ~torch.isin(batch["category"].long(), self.skip.to(phi.device))
        if not bool(keep.any()):
            return phi.new_zeros(())
        sub = {key: value[keep] for key, value in batch.items()}
        with torch.no_grad():
            target, _ = self.teacher(sub, hypotheses=True)
        k = min(target.shape[1], phi.shape[1])
        # the mean over the whole batch, so that the term's weight does not depend on the anchored share
        return self.weight * ((phi[keep][:, :k] - target[:, :k]) ** 2).mean((1, 2)).sum() / phi.shape[0]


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
    if opt_cfg.freeze_init:
        freeze_entries(model, frozen_entries(model, load_model(opt_cfg.freeze_from or opt_cfg.init_from)))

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

    anchor = _Anchor(opt_cfg, device) if opt_cfg.anchor > 0 else None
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
            mirrored = torch.zeros(len(batches[k]), dtype=torch.bool)
            if opt_cfg.mirror > 0:
                gen = torch.Generator().manual_seed(opt_cfg.seed * 1_000_003 + state["global_step"] * 31 + group.rank)
                mirrored = torch.rand(len(batches[k]), generator=gen) < opt_cfg.mirror
                batch = mirror_batch(batch, mirrored)
            if model.hypotheses > 1:
                phi, logits = forward(batch, hypotheses=True)
                ctrl = model.hypothesis_control_points(batch, phi)
                loss = hypothesis_loss(ctrl, logits, batch["sdf"], batch["reference"], vehicle, config.loss).total.mean()
            else:
                phi = forward(batch)
                ctrl = model.control_points(batch, phi)
                loss = planner_loss(ctrl, batch["sdf"], batch["reference"], vehicle, config.loss).total.mean()
                phi = phi[:, None]
            if anchor is not None:
                loss = loss + anchor(batch, phi, mirrored)
            optimizer.zero_grad(set_to_none=True)
            # every rank takes the same decisions (a step all ranks skip together; rank 0's clock); the
            # budget counts every part of a resumed run
            finite, mean_loss, stop = group.agree(loss.detach(), elapsed0 + time.perf_counter() - t_start > budget)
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
    if finished and group.main:  # the last epoch's weights without the optimizer state, for bundling
        save_checkpoint(out / "final.pt", model, {**meta(), "metrics": state["history"][-1] if state["history"] else {}})
    return TrainResult(state["history"], float(state["best_accuracy"]), best_path, last_path, finished)
