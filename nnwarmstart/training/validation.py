"""Validation of a network during training: loss terms and the accuracy of the best-scored and of any
hypothesis, judged by a function passed in (the exact checker from the command layer, else the SDF proxy)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Mapping

import torch

from ..footprint import Vehicle
from ..losses import LossConfig, feasible_by_sdf, hypothesis_loss, path_samples, planner_loss
from ..network import PlannerNet
from .data import PackedScenarios

#: A validation judge: control points (B, N, 2) float64 CPU and the CPU batch -> feasible (B,) bool.
Judge = Callable[[torch.Tensor, Mapping[str, torch.Tensor]], torch.Tensor]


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
