"""Training the learned reversing seed (:class:`nnwarmstart.maneuver_net.ManeuverNet`).

Data
    Scenarios of the ``parking`` generator's families (:func:`training_scenario`) drawn from seeds other than
    the evaluation split's (:data:`TRAIN_SEED`, :data:`VAL_SEED`), each with a maneuver of the reversing search; stored once as ``.npz`` (the centred window's occupancy and SDF,
    the goal and start curvature in the start frame, the reference poses) and mirrored across the car's axis
    at random during training (a parking scene mirrored is one of the other side). Batches draw the scenarios
    uniformly, or the families of ``boost`` ``boost_factor`` times as often (:meth:`ManeuverData.draw_weights`).
Loss
    The paper's loss (:func:`nnwarmstart.losses.planner_loss`: curvature, collision pulled towards the
    reference, the SDF hinge, the gated total curvature) of every segment as a forward curve, summed over a
    hypothesis' segments; winner-takes-all over the direction patterns as
    :func:`nnwarmstart.losses.hypothesis_loss` does for the forward network (the winner gets the loss, the
    others ``wta_epsilon`` of it), and a score head trained by cross entropy against "every segment free of
    curvature and collision terms". Two optional terms join each hypothesis' loss before the winner is
    picked: ``length_weight`` times the maneuver's length [m] (:func:`segment_lengths`, summed over its
    segments) and ``track_weight`` times the mean distance [m] of its samples from the reference maneuver's
    path (:func:`track_distance`). ``kappa_margin`` trains the curvature term (and the score's target)
    against a limit that share below the vehicle's, so that near misses of the limit fall inside it.
More patterns
    ``patterns`` (``nnws train-maneuver --cusps``) trains a network with those direction patterns; from an
    ``init`` checkpoint with fewer, :func:`nnwarmstart.maneuver_net.grow_patterns` copies its weights into
    it. A new head that started worse than the others everywhere would never win the winner-takes-all and
    never learn; optionally, for the first ``warmup_steps`` steps every pattern the init lacks gets its full
    loss on every scenario (``also`` of :func:`maneuver_loss`), as if it had won too, on the trunk's
    features detached (its head alone learns, so that its early, large losses leave the trunk and the other
    heads alone). Measured with a fourth pattern, it is not needed (docs/reversing.md, "More cusps"): the
    new head wins at once where the old ones fail.
Validation
    The best-scored hypothesis of each validation scenario judged by :func:`nnwarmstart.losses.feasible_by_sdf`
    on every segment (the fast proxy of the exact checker); ``best.pt`` keeps the best validation rate.
Resuming
    ``last.pt`` (weights, Adam state, step, random state) every ``checkpoint_every`` steps; ``resume=True``
    continues from it with the same settings.
"""

from __future__ import annotations

import csv
import json
import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np
import torch

from ..bspline import DEFAULT_DEGREE, basis_matrices
from ..errors import CheckpointError, InputError
from ..footprint import Vehicle
from ..losses import LossConfig, feasible_by_sdf, planner_loss
from ..maneuver_net import CENTRE_SHIFT, ManeuverNet, ManeuverNetConfig, centred_window, grow_patterns, \
    load_maneuver_model, save_maneuver_model
from ..checkpoint_format import load_checkpoint
from .data import mirror_batch

#: Seeds of the training and validation scenarios (the evaluation split is ``PARKING_SEED``, 8008).
TRAIN_SEED = 5151
VAL_SEED = 6262
#: The training scenarios' search budget [expansions] (:func:`training_scenario`).
TRAIN_SEARCH_EXPANSIONS = 600
#: Reference poses kept per scenario (resampled evenly along the maneuver).
REFERENCE_POSES = 96


@dataclass(frozen=True)
class ManeuverTrainConfig:
    """Settings of :func:`train_maneuver`: data sizes, optimisation (Adam ``lr``, ``batch``, ``steps``),
    the loss' ``samples`` per segment, ``wta_epsilon`` and ``score_weight``, ``seed`` (weights, batches,
    mirroring), ``init_forward`` (start the map encoder from the bundled forward network), checkpoints and
    validation every ``checkpoint_every`` steps; ``cosine``: the learning rate falls from ``lr`` to 0 along a
    cosine over the steps; ``init``: start from the weights of this maneuver checkpoint (a continued run);
    ``exclude``: parking families left out of the training and validation scenarios (a held-out family for a
    leave-one-family-out figure); ``length_weight`` [1/m] and ``track_weight`` [1/m]: weights of the optional
    length and reference-track terms of :func:`maneuver_loss` (0: off); ``kappa_margin``: the loss' curvature
    limit is ``(1 - kappa_margin)`` times the vehicle's (0: the vehicle's own); ``sdf_margin`` [m]: the
    clearance target of the loss' SDF hinge (None: :class:`~nnwarmstart.losses.LossConfig`'s); ``boost``:
    parking families whose training scenarios are drawn ``boost_factor`` times as often as the others'
    (none: uniformly);
    ``patterns``: the network's direction patterns (None: the init's, else the default three; an init with
    fewer is grown by :func:`nnwarmstart.maneuver_net.grow_patterns`); ``warmup_steps``: for so many first
    steps the patterns the init lacks (none without an init) get their full loss on every scenario, their heads
    on the trunk's features detached."""

    n_train: int = 3000
    n_val: int = 200
    steps: int = 6000
    batch: int = 32
    lr: float = 5e-4
    samples: int = 256
    wta_epsilon: float = 0.05
    score_weight: float = 0.1
    seed: int = 0
    init_forward: bool = True
    checkpoint_every: int = 250
    cosine: bool = False
    init: str | None = None
    exclude: tuple[str, ...] = ()
    length_weight: float = 0.0
    track_weight: float = 0.0
    kappa_margin: float = 0.0
    sdf_margin: float | None = None
    boost: tuple[str, ...] = ()
    boost_factor: float = 3.0
    patterns: tuple[tuple[int, ...], ...] | None = None
    warmup_steps: int = 0

    def __post_init__(self) -> None:
        for name in ("n_train", "n_val", "steps", "batch", "samples", "checkpoint_every"):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < 1:
                raise InputError(f"ManeuverTrainConfig.{name} must be a positive integer, got {v!r}")
        if not self.lr > 0:
            raise InputError(f"ManeuverTrainConfig.lr must be positive, got {self.lr}")
        for name in ("length_weight", "track_weight"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v >= 0):
                raise InputError(f"ManeuverTrainConfig.{name} must be a finite number >= 0, got {v!r}")
        if not (isinstance(self.kappa_margin, (int, float)) and 0.0 <= self.kappa_margin < 0.5):
            raise InputError(f"ManeuverTrainConfig.kappa_margin must lie in [0, 0.5), got {self.kappa_margin!r}")
        if self.sdf_margin is not None and not (isinstance(self.sdf_margin, (int, float))
                                                and not isinstance(self.sdf_margin, bool)
                                                and 0.0 <= self.sdf_margin <= 1.0):
            raise InputError(f"ManeuverTrainConfig.sdf_margin must be None or lie in [0, 1] m, got {self.sdf_margin!r}")
        from ..scenarios.parking import PARKING_FAMILIES

        object.__setattr__(self, "exclude", tuple(self.exclude))
        unknown = [f for f in self.exclude if f not in PARKING_FAMILIES]
        if unknown or len(self.exclude) >= len(PARKING_FAMILIES):
            raise InputError(f"ManeuverTrainConfig.exclude must name some (not all) of {', '.join(PARKING_FAMILIES)}, "
                             f"got {list(self.exclude)}")
        object.__setattr__(self, "boost", tuple(self.boost))
        if any(f not in PARKING_FAMILIES for f in self.boost):
            raise InputError(f"ManeuverTrainConfig.boost must name families of {', '.join(PARKING_FAMILIES)}, "
                             f"got {list(self.boost)}")
        if not (isinstance(self.boost_factor, (int, float)) and math.isfinite(self.boost_factor)
                and self.boost_factor > 0):
            raise InputError(f"ManeuverTrainConfig.boost_factor must be a positive number, got {self.boost_factor!r}")
        if self.patterns is not None:
            object.__setattr__(self, "patterns", ManeuverNetConfig(patterns=self.patterns).patterns)
        if not isinstance(self.warmup_steps, int) or isinstance(self.warmup_steps, bool) or self.warmup_steps < 0:
            raise InputError(f"ManeuverTrainConfig.warmup_steps must be an integer >= 0, got {self.warmup_steps!r}")


# ---------------------------------------------------------------------------- data
def _reference(poses: np.ndarray, start: Any, n: int) -> np.ndarray:
    """The reference maneuver's poses (R, >=3) in the start frame, resampled to ``n`` rows evenly in arc length."""
    from ..geometry import to_local

    local = to_local(np.asarray(poses[:, :3], dtype=float), start)
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(local[:, :2], axis=0).T))])
    idx = np.searchsorted(s, np.linspace(0.0, s[-1], n)).clip(0, len(s) - 1)
    return local[idx].astype(np.float32)


def training_scenario(seed: int, index: int, vehicle: Vehicle | None = None) -> Any:
    """Training scenario ``index`` of ``seed``: a draw of the parking family ``index % 9``
    (:func:`nnwarmstart.scenarios.parking.draw`) with a maneuver of the planner's own reversing search (its
    greedy default lattice without the shortcut pass, up to :data:`TRAIN_SEARCH_EXPANSIONS` expansions: about
    8 times cheaper than the split's thorough reference search, and only the loss' collision pull reads it;
    fixed here so that tuning the planner's search leaves the data alone), redrawn until the search
    finds one (deterministic: the search budget counts expansions, not time)."""
    from ..errors import PoseError
    from ..scenarios.parking import PARKING_FAMILIES, draw
    from ..scenarios.scenario import Scenario
    from ..search.reverse import ReverseSearchConfig, search_maneuver

    vehicle = Vehicle() if vehicle is None else vehicle
    family = PARKING_FAMILIES[index % len(PARKING_FAMILIES)]
    cfg = ReverseSearchConfig(max_expansions=TRAIN_SEARCH_EXPANSIONS, shortcut=False)
    for attempt in range(16):
        grid, start, goal = draw(np.random.default_rng([seed, index, attempt]), family, vehicle)
        try:
            res = search_maneuver(grid, start, goal, vehicle, 600_000.0, cfg)
        except PoseError:
            continue
        if res.found:
            return Scenario(grid, start, goal, res.poses, family)
    raise InputError(f"training scenario {seed}:{index} ({family}): no solvable draw in 16 tries")


def build_maneuver_data(path: str | Path, seed: int, n: int, progress: bool = True) -> Path:
    """Draw ``n`` parking scenarios of ``seed`` with their references and store their centred windows at
    ``path`` (.npz); continues a partial file of the same seed (``path``.partial.npz) after an interruption."""
    from tqdm import tqdm

    path = Path(path)
    if path.is_file():
        return path
    partial = path.with_suffix(".partial.npz")
    cols: dict[str, list[Any]] = {"occupied": [], "sdf": [], "goal": [], "kappa0": [], "reference": [], "family": []}
    if partial.is_file():
        with np.load(partial) as f:
            if int(f["seed"]) == seed:
                for k in cols:
                    cols[k] = list(f[k])
    path.parent.mkdir(parents=True, exist_ok=True)

    def save(target: Path) -> None:
        tmp = target.with_name(target.stem + f".{id(cols)}.tmp.npz")
        np.savez_compressed(tmp, seed=seed, **{k: np.asarray(v) for k, v in cols.items()})
        tmp.replace(target)

    for i in tqdm(range(len(cols["goal"]), n), desc=f"parking scenarios (seed {seed})", disable=not progress,
                  initial=len(cols["goal"]), total=n):
        sc = training_scenario(seed, i)
        window = centred_window(sc.grid, sc.start)
        g = sc.goal.relative_to(sc.start)
        cols["occupied"].append(np.packbits(window.occupied.astype(bool), axis=-1))
        cols["sdf"].append(np.asarray(window.sdf, dtype=np.float16))
        cols["goal"].append(np.array([g.x, g.y, g.theta], dtype=np.float32))
        cols["kappa0"].append(np.float32(sc.start.kappa))
        cols["reference"].append(_reference(sc.reference, sc.start, REFERENCE_POSES))
        cols["family"].append(sc.category)
        if (i + 1) % 200 == 0:
            save(partial)
    save(path)
    partial.unlink(missing_ok=True)
    return path


class ManeuverData:
    """The stored scenarios as tensors (without the families of ``exclude``); :meth:`batch` gives the
    network's batch dict, mirrored on request."""

    def __init__(self, path: str | Path, exclude: tuple[str, ...] = ()) -> None:
        with np.load(Path(path)) as f:
            keep = np.array([str(x) not in exclude for x in f["family"]], dtype=bool)
            self.occupied = torch.from_numpy(np.unpackbits(f["occupied"][keep], axis=-1)[..., :128].astype(np.float32))
            self.sdf = torch.from_numpy(f["sdf"][keep].astype(np.float32))
            self.goal = torch.from_numpy(f["goal"][keep])
            self.kappa0 = torch.from_numpy(f["kappa0"][keep].astype(np.float32))
            self.reference = torch.from_numpy(f["reference"][keep])
            self.family = [str(x) for x in f["family"][keep]]

    def __len__(self) -> int:
        return int(self.goal.shape[0])

    def draw_weights(self, boost: tuple[str, ...] = (), factor: float = 1.0) -> np.ndarray:
        """Probabilities (len,) of drawing each scenario: ``factor`` times as high for the families of
        ``boost`` as for the others."""
        w = np.array([factor if f in boost else 1.0 for f in self.family], dtype=float)
        return w / w.sum()

    def batch(self, index: Any, mirror: Any = None) -> dict[str, torch.Tensor]:
        """Scenarios ``index``; where ``mirror`` (bool per scenario) holds, mirrored across the car's axis
        (window rows flipped, y and headings negated)."""
        idx = torch.as_tensor(index, dtype=torch.long)
        out = {"occupied": self.occupied[idx], "sdf": self.sdf[idx], "goal": self.goal[idx],
               "kappa0": self.kappa0[idx], "reference": self.reference[idx]}
        if mirror is not None:
            out = mirror_batch(out, mirror)
        return out


# ---------------------------------------------------------------------------- loss
def _window_points(ctrl: torch.Tensor) -> torch.Tensor:
    """Start-frame points in the centred window's frame (the start at ``(CENTRE_SHIFT, 0)``)."""
    return ctrl + ctrl.new_tensor([CENTRE_SHIFT, 0.0])


def segment_lengths(ctrl: torch.Tensor, samples: int) -> torch.Tensor:
    """Lengths (...,) [m] of the curves of control points ``ctrl`` (..., N, 2): the polyline through
    ``samples`` uniform parameters (differentiable)."""
    basis = basis_matrices(DEFAULT_DEGREE, ctrl.shape[-2], samples, like=ctrl)
    xy = basis.b0 @ ctrl
    return torch.linalg.vector_norm(xy[..., 1:, :] - xy[..., :-1, :], dim=-1).sum(-1)


def track_distance(ctrl: torch.Tensor, reference: torch.Tensor, samples: int) -> torch.Tensor:
    """Mean distance (B,) [m] of the points of maneuvers ``ctrl`` (B, S, N, 2) at ``samples`` uniform
    parameters of each segment from the nearest of the reference poses ``reference`` (B, R, >=2) (the same
    frame; differentiable in ``ctrl``)."""
    basis = basis_matrices(DEFAULT_DEGREE, ctrl.shape[-2], samples, like=ctrl)
    xy = (basis.b0 @ ctrl).reshape(ctrl.shape[0], -1, 2)
    return torch.cdist(xy, reference[..., :2].to(xy.dtype)).amin(-1).mean(-1)


def maneuver_loss(ctrls: list[torch.Tensor], logits: torch.Tensor, batch: dict[str, torch.Tensor],
                  vehicle: Vehicle, config: ManeuverTrainConfig, also: tuple[int, ...] = ()) -> dict[str, torch.Tensor]:
    """Winner-takes-all loss of the patterns' maneuvers (see the module docstring): ``total`` (B,), the
    per-pattern losses ``per`` (B, P) (the optional length and track terms included), ``feasible`` (B, P)
    (every segment free of curvature and collision terms) and ``winner`` (B,). The patterns of index
    ``also`` get their full loss wherever they do not win (the warm-up of new patterns)."""
    import torch.nn.functional as F

    b = logits.shape[0]
    margin = {} if config.sdf_margin is None else {"sdf_margin": float(config.sdf_margin)}
    cfg = LossConfig(samples=config.samples, collision_stride=max(1, config.samples // 128),
                     kappa_margin=config.kappa_margin, **margin)
    sdf, ref = batch["sdf"], batch["reference"].clone()
    ref[..., 0] += CENTRE_SHIFT
    per, feasible = [], []
    for ctrl in ctrls:
        s = ctrl.shape[1]
        flat = _window_points(ctrl).reshape(b * s, *ctrl.shape[2:])
        terms = planner_loss(flat, sdf.repeat_interleave(s, 0), ref.repeat_interleave(s, 0), vehicle, cfg)
        loss = terms.total.reshape(b, s).sum(1)
        if config.length_weight > 0:
            loss = loss + config.length_weight * segment_lengths(ctrl, config.samples).sum(1)
        if config.track_weight > 0:
            loss = loss + config.track_weight * track_distance(_window_points(ctrl), ref, config.samples // 4)
        per.append(loss)
        feasible.append(((terms.curv + terms.coll).detach() == 0).reshape(b, s).all(1))
    per_t, feas_t = torch.stack(per, 1), torch.stack(feasible, 1)
    winner = per_t.detach().argmin(1)
    rows = torch.arange(b)
    lose = torch.ones_like(per_t).scatter(1, winner[:, None], 0.0)
    others = (per_t * lose).sum(1) / max(1, per_t.shape[1] - 1)
    score = F.binary_cross_entropy_with_logits(logits, feas_t.to(logits.dtype), reduction="none").mean(1)
    total = per_t[rows, winner] + config.wta_epsilon * others + config.score_weight * score
    if also:
        extra = torch.zeros_like(per_t)
        extra[:, list(also)] = 1.0 - config.wta_epsilon / max(1, per_t.shape[1] - 1)
        total = total + (per_t * extra * lose).sum(1)
    return {"total": total, "per": per_t.detach(), "feasible": feas_t, "winner": winner}


def validation_rate(model: ManeuverNet, data: ManeuverData, chunk: int = 50) -> float:
    """Share of ``data`` whose best-scored hypothesis passes :func:`feasible_by_sdf` on every segment."""
    model.eval()
    ok = 0
    with torch.no_grad():
        for lo in range(0, len(data), chunk):
            batch = data.batch(range(lo, min(lo + chunk, len(data))))
            ctrls, _, logits = model(batch)
            best = logits.argmax(1)
            for i in range(batch["goal"].shape[0]):
                ctrl = _window_points(ctrls[int(best[i])][i])
                s = ctrl.shape[0]
                ok += bool(feasible_by_sdf(ctrl, batch["sdf"][i:i + 1].expand(s, -1, -1), model.vehicle).all())
    model.train()
    return ok / max(1, len(data))


# ---------------------------------------------------------------------------- loop
def train_maneuver(out_dir: str | Path, config: ManeuverTrainConfig | None = None, device: str = "cpu",
                   resume: bool = False, max_minutes: float | None = None, progress: bool = True,
                   data_dir: str | Path | None = None, log: Callable[[str], None] = print) -> Path:
    """Train a :class:`ManeuverNet` into ``out_dir`` (``best.pt``, ``last.pt``, ``history.csv``,
    ``config.json``); the data are drawn into ``data_dir`` (default ``out_dir``) first, once. Stops after
    ``config.steps`` steps or ``max_minutes`` of wall time (then validates and checkpoints). Returns the
    path of ``best.pt``."""
    from tqdm import tqdm

    from ..network import PlannerNet

    cfg = config or ManeuverTrainConfig()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    data_dir = out if data_dir is None else Path(data_dir)
    train_path = build_maneuver_data(data_dir / f"maneuver_train_{TRAIN_SEED}_{cfg.n_train}.npz", TRAIN_SEED,
                                     cfg.n_train, progress)
    val_path = build_maneuver_data(data_dir / f"maneuver_val_{VAL_SEED}_{cfg.n_val}.npz", VAL_SEED, cfg.n_val, progress)
    train, val = ManeuverData(train_path, cfg.exclude), ManeuverData(val_path, cfg.exclude)
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    if cfg.init is not None:
        model = load_maneuver_model(cfg.init)
        inherited = model.patterns
        if cfg.patterns is not None and cfg.patterns != model.patterns:
            model = grow_patterns(model, cfg.patterns)
    else:
        model = ManeuverNet.from_config(ManeuverNetConfig(patterns=cfg.patterns or ManeuverNetConfig().patterns))
        if cfg.init_forward:
            model.init_encoder_from(PlannerNet.default())
        inherited = model.patterns  # nothing to warm up: every head starts alike
    model.to(device).train()
    new_patterns = tuple(k for k, p in enumerate(model.patterns) if p not in inherited)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    step, best_rate = 0, -1.0
    last, best = out / "last.pt", out / "best.pt"
    settings = asdict(cfg)
    if resume and last.is_file():
        data = load_checkpoint(last)
        stored = data["meta"].get("train_config")
        if stored != json.loads(json.dumps(settings)):  # as JSON stores it (tuples become lists)
            raise CheckpointError(f"{last} was trained with other settings {stored}; start a new folder")
        model = load_maneuver_model(last, device).train()
        opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
        if "optimizer" in data:
            opt.load_state_dict(data["optimizer"])
        step, best_rate = int(data["meta"]["step"]), float(data["meta"]["best_rate"])
        rng = np.random.default_rng([cfg.seed, step])
        torch.manual_seed(cfg.seed + step)
    (out / "config.json").write_text(json.dumps(settings, indent=2))
    history = out / "history.csv"
    if not history.is_file() or not resume:
        history.write_text("step,loss,train_feasible,val_rate,minutes\n")
    t0 = time.time()
    running, running_feas, count = 0.0, 0.0, 0

    def checkpoint(rate: float) -> None:
        nonlocal best_rate
        meta = {"step": step, "best_rate": max(best_rate, rate), "val_rate": rate, "train_config": settings,
                "recipe": (f"nnws train-maneuver --steps {cfg.steps} --n-train {cfg.n_train} --batch {cfg.batch} "
                           f"--lr {cfg.lr} --seed {cfg.seed}" + (" --cosine" if cfg.cosine else "")
                           + ("" if cfg.init is None else f" --init {cfg.init}")
                           + "".join(f" --exclude {f}" for f in cfg.exclude)
                           + (f" --length-weight {cfg.length_weight}" if cfg.length_weight else "")
                           + (f" --track-weight {cfg.track_weight}" if cfg.track_weight else "")
                           + (f" --kappa-margin {cfg.kappa_margin}" if cfg.kappa_margin else "")
                           + ("" if cfg.sdf_margin is None else f" --sdf-margin {cfg.sdf_margin}")
                           + "".join(f" --boost {f}" for f in cfg.boost)
                           + (f" --boost-factor {cfg.boost_factor}" if cfg.boost else "")
                           + ("" if cfg.patterns is None else
                              " --cusps " + ",".join(str(len(p) - 1) for p in cfg.patterns))
                           + (f" --warmup-steps {cfg.warmup_steps}" if cfg.warmup_steps else ""))}
        if rate > best_rate:
            best_rate = rate
            save_maneuver_model(best, model, meta)
        save_maneuver_model(last, model, meta, opt)

    draw = train.draw_weights(cfg.boost, cfg.boost_factor) if cfg.boost else None
    bar = tqdm(total=cfg.steps, initial=step, desc="maneuver training", disable=not progress)
    while step < cfg.steps:
        idx = rng.integers(0, len(train), cfg.batch) if draw is None else rng.choice(len(train), cfg.batch, p=draw)
        batch = {k: v.to(device) for k, v in train.batch(idx, rng.random(cfg.batch) < 0.5).items()}
        warm = new_patterns if step < cfg.warmup_steps else ()
        ctrls, _, logits = model(batch, detach=warm)
        terms = maneuver_loss(ctrls, logits, batch, model.vehicle, cfg, warm)
        loss = terms["total"].mean()
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 10.0)
        if cfg.cosine:
            for group in opt.param_groups:
                group["lr"] = 0.5 * cfg.lr * (1.0 + math.cos(math.pi * step / cfg.steps))
        opt.step()
        step += 1
        running += float(loss.detach())
        running_feas += float(terms["feasible"].any(1).float().mean())
        count += 1
        bar.update(1)
        out_of_time = max_minutes is not None and time.time() - t0 > 60.0 * max_minutes
        if step % cfg.checkpoint_every == 0 or step == cfg.steps or out_of_time:
            rate = validation_rate(model, val)
            minutes = (time.time() - t0) / 60.0
            with history.open("a", newline="") as f:
                csv.writer(f).writerow([step, round(running / count, 4), round(running_feas / count, 4),
                                        round(rate, 4), round(minutes, 2)])
            bar.set_postfix(loss=f"{running / count:.3g}", val=f"{rate:.3f}")
            running, running_feas, count = 0.0, 0.0, 0
            checkpoint(rate)
            if out_of_time:
                log(f"stopped after {max_minutes} minutes at step {step}; --resume continues")
                break
    bar.close()
    return best


__all__ = ["ManeuverData", "ManeuverTrainConfig", "TRAIN_SEED", "VAL_SEED", "build_maneuver_data", "maneuver_loss",
           "segment_lengths", "track_distance", "train_maneuver", "validation_rate"]
