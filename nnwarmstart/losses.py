"""The paper's training loss (docs/design.md §6), batched and differentiable, plus a fast SDF-based judgement.

``L = L_curv + L_coll + w_sdf * L_sdf + s * gamma * L_tcurv`` per scenario, where

* ``L_curv = sum_i max(|kappa_i| - kappa_max, 0)`` over the ``M`` (1024) curvature samples. The paper's
  plain sum is kept (not a mean): one sharp violation costs what it cost in the paper, and the other
  terms were balanced against it there.
* ``L_tcurv = sum_i |kappa_i - kappa_{i-1}|`` (total variation of curvature).
* ``L_coll = sum_i sigma_i * sum_k |Pi_ik - R_ik| * l_i`` over the collision samples (every
  ``collision_stride``-th curvature sample): ``sigma_i = 1`` when the footprint at sample ``i`` is not in
  free space, ``Pi_ik`` are the 5 characteristic points (rear axle centre and 4 corners), ``R_ik`` the
  same points of the reference pose nearest to sample ``i`` and ``l_i`` the (detached) length of segment
  ``i``. Thanks to ``l_i`` the term is an integral along the path and does not depend on the number of
  samples. ``sigma`` carries no gradient; it is judged from the bilinear SDF (see below).
* ``L_sdf = sum_i sum_p max(margin - sdf(p_i), 0) * l_i`` over points ``p`` on the footprint outline: a
  hinge on the signed distance field, so a colliding path feels a gradient out of the obstacle even
  where the reference pull is weak (our addition, docs/design.md §6 last sentence).
* ``s = 1`` only for scenarios with ``L_curv + L_coll == 0`` (detached gate), ``gamma = 0.1``.

Cost control (the loss runs on ~1e5 poses per batch on a 2-core CPU): every collision sample is
screened with the vehicle's disc cover (8 discs; a disc is clear when the SDF at its centre is at least
its radius; the discs contain the rectangle, so clear discs mean a clear footprint, but they bulge past
the bumpers by up to 0.64 m). Only the ``outline_poses`` samples with the smallest disc clearance per
scenario get the exact outline test and the hinge; there ``sigma`` comes from the outline, elsewhere
from the discs (conservative).

* ``s = 1`` only for scenarios with ``L_curv + L_coll == 0`` (detached gate), ``gamma = 0.1``.

Hypotheses (:func:`hypothesis_loss`): a network with K hypotheses is trained winner-takes-all.
Per scenario, the hypothesis with the smallest loss (the winner) gets the loss above; every other one gets
``wta_epsilon`` times its loss (averaged over them), so a head that never wins still feels a gradient
towards a good path instead of dying, while being too small to pull the heads together. A score head
learns, by binary cross entropy (weight ``score_weight``), whether each hypothesis is feasible: the score
then predicts what the planner wants to know (refine the likeliest feasible first), not merely which
hypothesis wins the loss. The target is chosen by ``score_target``: ``"loss"`` (default) takes
feasible = ``L_curv + L_coll == 0`` of the per-hypothesis loss already computed (free; it agreed with
:func:`feasible_by_sdf` on 98.2-98.5 % of 600 paths of the bundled network, unperturbed and with phi
noise 0.1); ``"sdf"`` runs :func:`feasible_by_sdf` on ``score_samples`` samples (closer to the
exact checker, but ~150 ms more per batch of 128 with K = 4 on one CPU thread, about 30 % of a step).
Cost control: with ``select_samples`` set, all K hypotheses get the loss only on that many curvature
samples (collision stride scaled to keep the spacing), which picks the winner and gives the epsilon term;
the full loss (``samples``) runs on the winner alone. K hypotheses then cost about one full loss plus K
cheap ones instead of K full ones.

All geometry comes from the shared core: :func:`nnwarmstart.bspline.basis_matrices`, ``evaluate``,
``curvature``; :class:`nnwarmstart.footprint.Vehicle` (characteristic points, disc cover, point
placement); :func:`nnwarmstart.grid.bilinear_batch` (the fused form of ``bilinear``) on the
per-scenario SDF batch.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Any, NamedTuple

import numpy as np

from .bspline import DEFAULT_DEGREE, DEFAULT_SAMPLES, basis_matrices, curvature, evaluate
from .errors import InputError, ShapeError
from .footprint import Vehicle, place_body_points
from .grid import LOCAL_ORIGIN, LOCAL_RESOLUTION, bilinear_batch


#: Curvature tolerance of the feasibility rule (docs/design.md §7) [1/m].
KAPPA_TOLERANCE = 1e-3


@dataclass(frozen=True)
class LossConfig:
    """Weights and sampling of the training loss.

    ``gamma``: weight of the gated total-curvature term (paper: 0.1). ``samples``: curvature samples M
    (paper: 1024). ``collision_stride``: the collision terms use every k-th sample (their ``l_i`` weights
    keep the integral's scale). ``discs``: discs of the footprint cover used by the collision terms.
    ``sdf_weight``, ``sdf_margin`` [m]: weight and clearance target of the SDF hinge. ``outline_poses``:
    samples per scenario (those closest to obstacles) that get the outline test and the hinge;
    ``outline_spacing`` [m]: distance between the outline points there.

    For networks with K > 1 hypotheses (:func:`hypothesis_loss`): ``wta_epsilon``: weight of the
    non-winning hypotheses' mean loss; ``score_weight``: weight of the score's cross entropy;
    ``select_samples``: curvature samples of the per-hypothesis loss that picks the winner (``None``:
    the full loss on every hypothesis); ``score_target``: ``"loss"`` or ``"sdf"`` (see the module
    docstring); ``score_samples``: samples of the SDF judge when ``score_target == "sdf"``.
    ``kappa_margin``: the curvature term holds ``|kappa|`` to ``(1 - kappa_margin) kappa_max`` (0: the
    vehicle's own limit, the paper's term).
    """

    gamma: float = 0.1
    samples: int = DEFAULT_SAMPLES
    collision_stride: int = 8
    discs: int = 8
    sdf_weight: float = 1.0
    sdf_margin: float = 0.05
    outline_poses: int = 16
    outline_spacing: float = 0.4
    wta_epsilon: float = 0.02
    score_weight: float = 0.1
    select_samples: int | None = 256
    score_target: str = "loss"
    score_samples: int = 256
    kappa_margin: float = 0.0

    def __post_init__(self) -> None:
        if self.samples < 8 or not 1 <= self.collision_stride <= self.samples // 4:
            raise InputError(f"need samples >= 8 and 1 <= collision_stride <= samples/4, got {self.samples}, {self.collision_stride}")
        if self.discs < 1 or self.outline_poses < 1:
            raise InputError(f"LossConfig.discs and outline_poses must be >= 1, got {self.discs}, {self.outline_poses}")
        if not self.outline_spacing > 0:
            raise InputError(f"LossConfig.outline_spacing must be positive, got {self.outline_spacing}")
        if self.select_samples is not None and not 8 <= self.select_samples:
            raise InputError(f"LossConfig.select_samples must be None or >= 8, got {self.select_samples}")
        if self.score_target not in ("loss", "sdf"):
            raise InputError(f'LossConfig.score_target must be "loss" or "sdf", got {self.score_target!r}')
        if self.score_samples < 8:
            raise InputError(f"LossConfig.score_samples must be >= 8, got {self.score_samples}")
        for name in ("gamma", "sdf_weight", "sdf_margin", "wta_epsilon", "score_weight"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise InputError(f"LossConfig.{name} must be finite and >= 0, got {value}")
        if not (isinstance(self.kappa_margin, (int, float)) and 0.0 <= self.kappa_margin < 0.5):
            raise InputError(f"LossConfig.kappa_margin must lie in [0, 0.5), got {self.kappa_margin!r}")


class LossTerms(NamedTuple):
    """Per-scenario loss terms, each (B,): ``total`` (the one to minimise), ``curv``, ``tcurv``, ``coll``,
    ``sdf`` (the hinge, unweighted) and ``gate`` (1.0 where the total-curvature term was switched on)."""

    total: Any
    curv: Any
    tcurv: Any
    coll: Any
    sdf: Any
    gate: Any


@lru_cache(maxsize=32)
def _outline(front: float, rear: float, width: float, spacing: float) -> np.ndarray:
    w = width / 2.0
    corners = np.array([[front, w], [front, -w], [-rear, -w], [-rear, w]])
    pts = []
    for a, b in zip(corners, np.roll(corners, -1, axis=0)):
        n = max(int(math.ceil(np.hypot(*(b - a)) / spacing)), 1)
        pts.append(a + (b - a) * (np.arange(n)[:, None] / n))
    out = np.concatenate(pts)
    out.setflags(write=False)
    return out


def footprint_outline(vehicle: Vehicle, spacing: float) -> np.ndarray:
    """Body-frame points ``(K, 2)`` on the footprint rectangle's outline, corners included, neighbours at
    most ``spacing`` metres apart. A footprint sweeping forward in small steps cannot swallow an obstacle
    without its outline crossing it, so the outline suffices to judge collisions along a path."""
    if not spacing > 0:
        raise InputError(f"outline spacing must be positive, got {spacing}")
    return _outline(vehicle.front, vehicle.rear, vehicle.width, float(spacing)).copy()


def _check_batch(ctrl: Any, sdf: Any) -> None:
    if ctrl.ndim != 3 or ctrl.shape[-1] != 2:
        raise ShapeError(f"control points must have shape (B, N, 2), got {tuple(ctrl.shape)}")
    if sdf.ndim != 3 or sdf.shape[0] != ctrl.shape[0]:
        raise ShapeError(f"sdf must have shape (B, H, W) with B = {ctrl.shape[0]}, got {tuple(sdf.shape)}")


def _collision_rows(samples: int, stride: int, device: Any) -> Any:
    """Indices of the collision samples: every ``stride``-th of ``samples``, always including the last."""
    import torch

    rows = list(range(0, samples, stride))
    if rows[-1] != samples - 1:
        rows.append(samples - 1)
    return torch.tensor(rows, device=device)


def path_samples(ctrl: Any, samples: int = DEFAULT_SAMPLES, degree: int = DEFAULT_DEGREE) -> tuple[Any, Any, Any]:
    """Poses ``(B, M, 3)`` (x, y, heading), curvature ``(B, M)`` and first derivative ``(B, M, 2)`` of
    control points ``(B, N, 2)`` at ``M`` uniform parameters (torch, differentiable)."""
    import torch

    basis = basis_matrices(degree, ctrl.shape[-2], samples, like=ctrl)
    xy, d1, d2 = evaluate(ctrl, basis)
    heading = torch.atan2(d1[..., 1], d1[..., 0])
    return torch.cat([xy, heading[..., None]], -1), curvature(d1, d2), d1


def field_at(sdf: Any, points: Any, resolution: float = LOCAL_RESOLUTION,
             origin: tuple[float, float] = LOCAL_ORIGIN) -> Any:
    """Per-scenario field ``sdf`` (B, H, W) at points ``(B, ..., 2)`` -> ``(B, ...)`` (bilinear, differentiable)."""
    return bilinear_batch(sdf, points, resolution, origin)


def disc_clearance(vehicle: Vehicle, poses: Any, sdf: Any, discs: int = 8, resolution: float = LOCAL_RESOLUTION,
                   origin: tuple[float, float] = LOCAL_ORIGIN) -> Any:
    """Clearance [m] of each disc of the vehicle's cover, SDF at its centre minus its radius, for poses
    ``(B, M, >=3)``: ``(B, M, discs)``; negative where the disc reaches into an obstacle or off the map."""
    _, radius = vehicle.disc_cover(discs)
    return field_at(sdf, vehicle.disc_centres(poses, discs), resolution, origin) - radius


def outline_clearance(vehicle: Vehicle, poses: Any, sdf: Any, spacing: float = 0.1,
                      resolution: float = LOCAL_RESOLUTION, origin: tuple[float, float] = LOCAL_ORIGIN) -> Any:
    """Smallest SDF [m] over the footprint outline points (``spacing`` apart) for poses ``(B, M, >=3)``: (B, M)."""
    pts = place_body_points(footprint_outline(vehicle, spacing), poses)
    return field_at(sdf, pts, resolution, origin).amin(-1)


def planner_loss(ctrl: Any, sdf: Any, reference: Any, vehicle: Vehicle | None = None,
                 config: LossConfig | None = None, resolution: float = LOCAL_RESOLUTION,
                 origin: tuple[float, float] = LOCAL_ORIGIN) -> LossTerms:
    """Per-scenario loss terms of control points ``ctrl`` (B, N, 2) in the start frame on signed distance
    fields ``sdf`` (B, H, W) [m] with reference poses ``reference`` (B, R, >=3). Differentiable in ``ctrl``."""
    import torch

    vehicle = vehicle or Vehicle()
    cfg = config or LossConfig()
    _check_batch(ctrl, sdf)
    if reference.ndim != 3 or reference.shape[0] != ctrl.shape[0] or reference.shape[-1] < 3:
        raise ShapeError(f"reference must have shape (B, R, >=3), got {tuple(reference.shape)}")
    sdf = sdf.to(ctrl.dtype)
    basis = basis_matrices(DEFAULT_DEGREE, ctrl.shape[-2], cfg.samples, like=ctrl)
    d1, d2 = basis.b1 @ ctrl, basis.b2 @ ctrl
    kappa = curvature(d1, d2)
    curv = torch.relu(kappa.abs() - (1.0 - cfg.kappa_margin) * vehicle.kappa_max).sum(-1)
    tcurv = (kappa[:, 1:] - kappa[:, :-1]).abs().sum(-1)

    rows = _collision_rows(cfg.samples, cfg.collision_stride, ctrl.device)
    xy = basis.b0[rows] @ ctrl
    seg = torch.linalg.vector_norm(xy[:, 1:] - xy[:, :-1], dim=-1).detach()
    tangent = d1[:, rows[1:]]
    cp = torch.cat([xy[:, 1:], torch.atan2(tangent[..., 1], tangent[..., 0])[..., None]], -1)
    with torch.no_grad():
        discs = disc_clearance(vehicle, cp, sdf, cfg.discs, resolution, origin).amin(-1)
        worst = discs.topk(min(cfg.outline_poses, cp.shape[1]), dim=1, largest=False).indices
    sigma = (discs < 0).to(ctrl.dtype)
    near = torch.gather(cp, 1, worst[..., None].expand(-1, -1, cp.shape[-1]))
    outline = field_at(sdf, place_body_points(footprint_outline(vehicle, cfg.outline_spacing), near), resolution, origin)
    sigma = sigma.scatter(1, worst, (outline.detach().amin(-1) < 0).to(ctrl.dtype))
    hinge = (torch.relu(cfg.sdf_margin - outline).sum(-1) * torch.gather(seg, 1, worst)).sum(-1)

    ref = reference[..., :3].to(ctrl.dtype)
    with torch.no_grad():
        nearest = torch.cdist(cp[..., :2], ref[..., :2]).argmin(-1)
    ref_pts = vehicle.characteristic_points(torch.gather(ref, 1, nearest[..., None].expand(-1, -1, 3)))
    own_pts = vehicle.characteristic_points(cp)
    pull = torch.sqrt(((own_pts - ref_pts) ** 2).sum(-1) + 1e-12).sum(-1)
    coll = (sigma * pull * seg).sum(-1)

    gate = ((curv + coll).detach() == 0).to(ctrl.dtype)
    total = curv + coll + cfg.sdf_weight * hinge + gate * cfg.gamma * tcurv
    return LossTerms(total, curv, tcurv, coll, hinge, gate)


class HypothesisTerms(NamedTuple):
    """Per-scenario terms of :func:`hypothesis_loss`, each (B,) unless said: ``total`` (to minimise),
    ``path`` (the winner's full loss terms, a :class:`LossTerms`), ``others`` (mean loss of the other
    hypotheses, as weighed by ``wta_epsilon``), ``score`` (mean cross entropy of the K scores),
    ``winner`` (index of the winning hypothesis), ``feasible`` (B, K) the score targets (``None`` for K = 1)."""

    total: Any
    path: LossTerms
    others: Any
    score: Any
    winner: Any
    feasible: Any


def _repeat(x: Any, k: int) -> Any:
    """``x`` (B, ...) -> (B * K, ...), each scenario repeated K times in a row (hypothesis-major inside)."""
    return x.repeat_interleave(k, 0) if k > 1 else x


def hypothesis_loss(ctrl: Any, logits: Any, sdf: Any, reference: Any, vehicle: Vehicle | None = None,
                    config: LossConfig | None = None, resolution: float = LOCAL_RESOLUTION,
                    origin: tuple[float, float] = LOCAL_ORIGIN) -> HypothesisTerms:
    """Winner-takes-all loss of K hypotheses ``ctrl`` (B, K, N, 2) with score logits ``logits`` (B, K)
    (see the module docstring). For K = 1 it is :func:`planner_loss` (no score term). Vectorised over
    K: the hypotheses are reshaped to a batch of B * K; differentiable in ``ctrl`` and ``logits``."""
    import dataclasses

    import torch
    import torch.nn.functional as F

    vehicle = vehicle or Vehicle()
    cfg = config or LossConfig()
    if ctrl.ndim != 4 or ctrl.shape[-1] != 2:
        raise ShapeError(f"hypotheses must have shape (B, K, N, 2), got {tuple(ctrl.shape)}")
    b, k = ctrl.shape[:2]
    if tuple(logits.shape) != (b, k):
        raise ShapeError(f"score logits must have shape ({b}, {k}), got {tuple(logits.shape)}")
    rows = torch.arange(b, device=ctrl.device)
    if k == 1:
        terms = planner_loss(ctrl[:, 0], sdf, reference, vehicle, cfg, resolution, origin)
        zero = terms.total.new_zeros(b)
        return HypothesisTerms(terms.total, terms, zero, zero, rows.new_zeros(b), None)
    flat = ctrl.reshape(b * k, *ctrl.shape[2:])
    sdf_k, ref_k = _repeat(sdf, k), _repeat(reference, k)
    if cfg.select_samples is None or cfg.select_samples >= cfg.samples:
        every = planner_loss(flat, sdf_k, ref_k, vehicle, cfg, resolution, origin)
        per = every.total.reshape(b, k)
        winner = per.detach().argmin(1)
        path = LossTerms(*(t.reshape(b, k)[rows, winner] for t in every))
        proxy = every
    else:
        stride = max(1, min(cfg.collision_stride * cfg.select_samples // cfg.samples, cfg.select_samples // 4))
        cheap = dataclasses.replace(cfg, samples=cfg.select_samples, collision_stride=stride)
        proxy = planner_loss(flat, sdf_k, ref_k, vehicle, cheap, resolution, origin)
        per = proxy.total.reshape(b, k)
        winner = per.detach().argmin(1)
        path = planner_loss(ctrl[rows, winner], sdf, reference, vehicle, cfg, resolution, origin)
    lose = torch.ones_like(per).scatter(1, winner[:, None], 0.0)
    others = (per * lose).sum(1) / (k - 1)
    if cfg.score_target == "sdf":
        feasible = feasible_by_sdf(flat.detach(), sdf_k, vehicle, cfg.score_samples, resolution=resolution,
                                   origin=origin).reshape(b, k)
    else:
        feasible = ((proxy.curv + proxy.coll).detach() == 0).reshape(b, k)
    score = F.binary_cross_entropy_with_logits(logits, feasible.to(logits.dtype), reduction="none").mean(1)
    total = path.total + cfg.wta_epsilon * others + cfg.score_weight * score
    return HypothesisTerms(total, path, others, score, winner, feasible)


def feasible_by_sdf(ctrl: Any, sdf: Any, vehicle: Vehicle | None = None, samples: int = DEFAULT_SAMPLES,
                    spacing: float = 0.1, chunk: int = 64, resolution: float = LOCAL_RESOLUTION,
                    origin: tuple[float, float] = LOCAL_ORIGIN, min_clearance: float = 0.02) -> Any:
    """Fast batched judgement (B,) bool, no gradient: at ``samples`` uniform parameters the footprint
    outline (points ``spacing`` apart) has signed distance >= ``min_clearance``, ``|kappa| <= kappa_max +
    1e-3`` and the path never reverses (consecutive tangents point the same way). End poses hold by
    construction. The default 2 cm allows for the bilinear SDF overestimating the distance near cell
    corners; measured against the exact checker on 1,800 validation cases it agreed on 99.8 % (0 cm: 99.5 %).

    Poses whose 8-disc cover is clear are free without looking at the outline (the discs contain the
    rectangle), so only the few poses near obstacles cost the fine outline test. An approximation of
    the exact checker of docs/design.md §7 (``eval``), good as a training-time proxy: the bilinear SDF is not the
    exact distance to the cells' boxes, so paths within a few centimetres of a cell may be judged
    differently."""
    import torch

    vehicle = vehicle or Vehicle()
    _check_batch(ctrl, sdf)
    out = []
    with torch.no_grad():
        for lo in range(0, ctrl.shape[0], chunk):
            c, f = ctrl[lo:lo + chunk], sdf[lo:lo + chunk].to(ctrl.dtype)
            poses, kappa, d1 = path_samples(c, samples)
            ok = kappa.abs().amax(-1) <= vehicle.kappa_max + KAPPA_TOLERANCE
            ok &= ((d1[:, 1:] * d1[:, :-1]).sum(-1) > 0).all(-1)
            near = disc_clearance(vehicle, poses, f, 8, resolution, origin).amin(-1) < min_clearance
            for i in near.any(-1).nonzero(as_tuple=True)[0].tolist():
                if ok[i]:
                    sel = poses[i, near[i]][None]
                    ok[i] = bool(outline_clearance(vehicle, sel, f[i:i + 1], spacing, resolution, origin).amin() >= min_clearance)
            out.append(ok)
    return torch.cat(out) if out else torch.zeros(0, dtype=torch.bool)
