"""The learned reversing seed: a network that proposes maneuvers with cusps in one inference (docs/reversing.md).

The window
    The forward network (:mod:`nnwarmstart.network`) sees the 25.6 m window ahead of the start; a maneuver with
    reversing needs room behind the car too. :class:`ManeuverNet` reads the same kind of window centred on the
    start: the conservative 128 x 128 window at 0.2 m of a virtual pose :data:`CENTRE_SHIFT` (11.4 m) behind
    the start (:func:`centred_window`), so it covers 12.8 m on every side of the rear axle. Its map encoder is
    the forward network's (:func:`nnwarmstart.network.build_map_encoder`; training starts from the bundled
    forward weights).
The hypotheses
    One per pattern of directions of the network's config (``ManeuverNetConfig.patterns``; by default
    :data:`PATTERNS`: forward-reverse, forward-reverse-forward, forward-reverse-forward-reverse; a checkpoint
    that names none has these three), each the poses of its cusps and the tree outputs ``phi`` of each of its
    segments, and one score logit per pattern (the probability that the maneuver is feasible).
    :func:`grow_patterns` gives a network more patterns, starting from the weights of one with fewer.
The segments
    Nodes ``N_0`` (the start), the cusps, ``N_S`` (the goal). Segment ``i`` joins ``N_i`` and ``N_{i+1}``:
    driven forward it is the tree curve (:func:`nnwarmstart.bspline.tree_control_points`) from ``N_i`` to
    ``N_{i+1}``; driven in reverse the tree curve from ``N_{i+1}`` to ``N_i`` with the same headings (a reverse
    segment driven backwards in time is a forward path, as :class:`~nnwarmstart.maneuver.Segment` stores it).
    Position and heading are therefore continuous at every cusp by construction, and the curvature may jump
    there as a cusp allows. The start curvature of the first segment is the car's; after a cusp, and at the
    goal, it is 0.
The cusps
    Each cusp is an offset from a prior: the point ``j / S`` of the way from the start to the goal, with the
    heading turned ``j / S`` of the way (:func:`prior_turn`: a half turn turns away from the goal's side, the
    same way in float32 and float64); the network adds up to :data:`CUSP_REACH` metres and ``pi`` radians
    (tanh outputs), so an untrained network proposes the prior maneuver rather than cusps at the start.
Training
    :mod:`nnwarmstart.training.maneuver`: the paper's loss per segment, winner-takes-all over the patterns.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import torch
from torch import nn

from ._array import array_module
from .bspline import BSplinePath, n_outputs, tree_control_points, tree_degree
from .checkpoint_format import load_checkpoint, save_checkpoint
from .errors import CheckpointError, InputError, ShapeError
from .footprint import Vehicle
from .geometry import Pose
from .grid import LOCAL_REAR, LOCAL_RESOLUTION, LOCAL_SIZE, OccupancyGrid
from .maneuver import Maneuver, Segment
from .network import SDF_SCALE, MapEncoding, NetConfig, _run_layers, build_map_encoder, config_from_dict

#: The default direction patterns of the hypotheses, one per hypothesis (+1 forward, -1 reverse), in driving
#: order: those of a checkpoint that names none.
PATTERNS: tuple[tuple[int, ...], ...] = ((1, -1), (1, -1, 1), (1, -1, 1, -1))
#: How far [m] the virtual pose of the centred window lies behind the start: the window then reaches
#: ``LOCAL_SIZE * LOCAL_RESOLUTION / 2`` (12.8 m) behind and ahead of the rear axle.
CENTRE_SHIFT = LOCAL_SIZE * LOCAL_RESOLUTION / 2 - LOCAL_REAR
#: Half the side [m] of the centred window: a goal farther from the start along either axis is not proposed for.
HALF_WINDOW = LOCAL_SIZE * LOCAL_RESOLUTION / 2
#: The largest offset [m] of a cusp from its prior along each axis.
CUSP_REACH = 8.0
#: A goal heading within this [rad] of +-pi is a half turn of no direction of its own (:func:`prior_turn`).
HALF_TURN_TIE = 1e-4
#: Checkpoints of this network say so in their metadata (``meta["kind"]``).
KIND = "maneuver"
#: Where :meth:`ManeuverNet.default` looks for the bundled weights.
DEFAULT_MANEUVER_WEIGHTS = Path(__file__).resolve().parent / "data" / "maneuver_default.pt"


def alternating_patterns(cusps: Any) -> tuple[tuple[int, ...], ...]:
    """The direction patterns that start forward and change direction at every node, one per cusp count of
    ``cusps`` (``(1, 2, 3)`` gives :data:`PATTERNS`, ``4`` adds forward-reverse-forward-reverse-forward)."""
    try:
        counts = [int(c) for c in cusps]
    except (TypeError, ValueError) as exc:
        raise InputError(f"cusp counts must be integers, got {cusps!r}") from exc
    if not counts or any(c < 1 for c in counts) or len(set(counts)) != len(counts):
        raise InputError(f"cusp counts must be distinct integers >= 1, got {list(cusps)}")
    return tuple(tuple(1 if i % 2 == 0 else -1 for i in range(c + 1)) for c in counts)


def _check_patterns(patterns: Any) -> tuple[tuple[int, ...], ...]:
    """``patterns`` as a tuple of tuples (a checkpoint's JSON stores lists); :class:`InputError` unless every
    pattern has at least two segments, each +1 or -1, a direction change at every cusp, and no pattern twice."""
    try:
        out = tuple(tuple(int(d) for d in p) for p in patterns)
    except (TypeError, ValueError) as exc:
        raise InputError(f"patterns must be sequences of +1 / -1, got {patterns!r}") from exc
    bad = [p for p in out if len(p) < 2 or any(d not in (1, -1) for d in p) or any(a == b for a, b in zip(p, p[1:]))]
    if not out or bad or len(set(out)) != len(out):
        raise InputError(f"patterns must be distinct sequences of at least two alternating +1 / -1, got {patterns!r}")
    return out


@dataclass(frozen=True)
class ManeuverNetConfig:
    """Architecture of :class:`ManeuverNet`: ``depth`` (tree depth of every segment), ``width``, ``hidden``,
    ``use_sdf``, ``patch`` as :class:`nnwarmstart.network.NetConfig`; ``patterns``: the direction patterns
    of the hypotheses, one head each (a checkpoint without the entry has :data:`PATTERNS`)."""

    depth: int = 3
    width: int = 32
    hidden: int = 256
    use_sdf: bool = True
    patch: int = 4
    patterns: tuple[tuple[int, ...], ...] = PATTERNS

    def __post_init__(self) -> None:
        NetConfig(self.depth, self.width, self.hidden, self.use_sdf, self.patch)  # the same rules
        object.__setattr__(self, "patterns", _check_patterns(self.patterns))

    @classmethod
    def from_dict(cls, values: Mapping[str, Any]) -> "ManeuverNetConfig":
        """From a mapping; unknown keys raise :class:`InputError`."""
        return config_from_dict(cls, values, "maneuver network")


def centred_frame(start: Pose) -> Pose:
    """The virtual pose whose network window is centred on ``start``: :data:`CENTRE_SHIFT` behind it."""
    return Pose(-CENTRE_SHIFT, 0.0, 0.0).to_world(start)


def centred_window(grid: OccupancyGrid, start: Pose) -> OccupancyGrid:
    """The conservative 128 x 128 window at 0.2 m of ``grid`` centred on ``start`` (in the frame of
    :func:`centred_frame`: the start lies at ``(CENTRE_SHIFT, 0)`` heading +x)."""
    if not isinstance(grid, OccupancyGrid):
        raise InputError(f"grid must be an OccupancyGrid, got {type(grid).__name__}")
    if not isinstance(start, Pose):
        raise InputError(f"start must be a Pose, got {type(start).__name__}")
    return grid.local(centred_frame(start))


def goal_in_window(goal_local: Any) -> bool:
    """Whether a goal ``(x, y, ...)`` in the start's frame lies inside the centred window."""
    return abs(float(goal_local[0])) < HALF_WINDOW and abs(float(goal_local[1])) < HALF_WINDOW


def _n_outputs(pattern: tuple[int, ...], depth: int) -> int:
    return 4 * (len(pattern) - 1) + len(pattern) * n_outputs(depth)


def _frame_points(ctrl: Any, frame: Any) -> Any:
    """Control points ``ctrl`` (..., N, 2) given in the frame of poses ``frame`` (..., 3), in the outer frame
    (numpy or torch)."""
    xp = array_module(ctrl, frame)
    c, s = xp.cos(frame[..., 2]), xp.sin(frame[..., 2])
    x = c[..., None] * ctrl[..., 0] - s[..., None] * ctrl[..., 1] + frame[..., None, 0]
    y = s[..., None] * ctrl[..., 0] + c[..., None] * ctrl[..., 1] + frame[..., None, 1]
    return xp.stack([x, y], -1)


def _relative(pose: Any, frame: Any) -> Any:
    """Poses ``pose`` (..., 3) in the frames ``frame`` (..., 3) (numpy or torch)."""
    xp = array_module(pose, frame)
    c, s = xp.cos(frame[..., 2]), xp.sin(frame[..., 2])
    dx, dy = pose[..., 0] - frame[..., 0], pose[..., 1] - frame[..., 1]
    dth = xp.arctan2(xp.sin(pose[..., 2] - frame[..., 2]), xp.cos(pose[..., 2] - frame[..., 2]))
    return xp.stack([c * dx + s * dy, -s * dx + c * dy, dth], -1)


def prior_turn(goal: Any) -> Any:
    """The heading change (B,) [rad] the cusp priors spread over a maneuver to ``goal`` (B, 3) in the start
    frame: the wrapped heading difference in (-pi, pi]. A half turn (within :data:`HALF_TURN_TIE` of pi,
    as the turning families' goals are) has no direction of its own: the rounding of the goal heading would
    pick one (a float32 copy of pi - 1e-9 wraps to -pi, the float64 value to +pi), so it is fixed by the side
    the goal lies on: -pi for a goal to the left (y > 0), +pi otherwise. Mirrored scenes then get mirrored
    priors and float32 and float64 inputs the same prior (numpy or torch)."""
    xp = array_module(goal)
    turn = xp.arctan2(xp.sin(goal[:, 2]), xp.cos(goal[:, 2]))
    one = xp.ones_like(turn)
    half = math.pi * xp.where(goal[:, 1] > 0, -one, one)
    return xp.where(xp.abs(turn) > math.pi - HALF_TURN_TIE, half, turn)


def cusp_priors(goal: Any, n_segments: int) -> Any:
    """The prior cusp poses (B, S - 1, 3) of an ``n_segments`` maneuver to ``goal`` (B, 3) in the start frame:
    the point ``j / S`` of the way, the heading turned ``j / S`` of :func:`prior_turn` (numpy or torch)."""
    xp = array_module(goal)
    turn = prior_turn(goal)
    rows = [xp.stack([goal[:, 0] * (j / n_segments), goal[:, 1] * (j / n_segments), turn * (j / n_segments)], -1)
            for j in range(1, n_segments)]
    return xp.stack(rows, 1)


def segment_control_points(raw: Any, goal: Any, kappa0: Any, pattern: tuple[int, ...], depth: int) -> tuple[Any, Any]:
    """One pattern's maneuvers from its raw outputs ``raw`` (B, n) (before tanh) for goals ``goal`` (B, 3)
    and start curvatures ``kappa0`` (B,) in the start frame: the control points (B, S, N, 2) of every segment
    as a forward curve in the start frame (a reverse segment from its end to its start) and the nodes
    (B, S + 1, 3) (start, cusps, goal). Numpy or torch (differentiable); the same operations either way."""
    xp = array_module(raw, goal, kappa0)
    b, n_seg = goal.shape[0], len(pattern)
    n_phi = n_outputs(depth)
    cusp = xp.tanh(raw[:, :4 * (n_seg - 1)]).reshape(b, n_seg - 1, 4)
    phi = xp.tanh(raw[:, 4 * (n_seg - 1):]).reshape(b, n_seg, n_phi)
    prior = cusp_priors(goal, n_seg)
    # heading offset from a (cos, sin) pair whose zero output means "no offset": atan2(s, 1 + c) in (-pi, pi)
    theta = prior[..., 2] + 2.0 * xp.arctan2(cusp[..., 3], 1.0 + cusp[..., 2] + 1e-6)
    cusps = xp.stack([prior[..., 0] + CUSP_REACH * cusp[..., 0], prior[..., 1] + CUSP_REACH * cusp[..., 1], theta], -1)
    nodes = xp.concatenate([goal[:, None, :3] * 0.0, cusps, goal[:, None, :3]], 1)
    ctrl = []
    for i, d in enumerate(pattern):
        a, e = (nodes[:, i], nodes[:, i + 1]) if d > 0 else (nodes[:, i + 1], nodes[:, i])
        k0 = kappa0 if (i == 0 and d > 0) else kappa0 * 0.0
        local = tree_control_points(_relative(e, a), k0, phi[:, i], depth)
        ctrl.append(_frame_points(local, a))
    return xp.stack(ctrl, 1), nodes


class ManeuverNet(MapEncoding, nn.Module):
    """Centred window + goal + start curvature -> one maneuver per pattern of ``patterns``, with score
    logits (see the module docstring). Inputs follow the forward network's batch contract (``occupied``,
    ``sdf`` of the centred window; ``goal`` (B, 3) and ``kappa0`` (B,) in the start frame)."""

    def __init__(self, depth: int = 3, width: int = 32, hidden: int = 256, use_sdf: bool = True, patch: int = 4,
                 vehicle: Vehicle | None = None, patterns: Any = PATTERNS) -> None:
        super().__init__()
        self.config = ManeuverNetConfig(depth, width, hidden, use_sdf, patch, patterns)
        if vehicle is not None and not isinstance(vehicle, Vehicle):
            raise InputError(f"vehicle must be a Vehicle, got {type(vehicle).__name__}")
        self.vehicle = vehicle or Vehicle()
        self.map_encoder = build_map_encoder(2 if use_sdf else 1, width, patch, hidden)
        self.pose_encoder = nn.Sequential(nn.Linear(5, 64), nn.ReLU(), nn.Linear(64, 64), nn.ReLU())
        self.trunk = nn.Sequential(nn.Linear(hidden + 64, hidden), nn.ReLU(), nn.Linear(hidden, hidden // 2), nn.ReLU())
        self.heads = nn.ModuleList(nn.Linear(hidden // 2, _n_outputs(p, depth)) for p in self.patterns)
        self.score_head = nn.Linear(hidden // 2, len(self.patterns))
        with torch.no_grad():  # start near the prior maneuvers with phi = 0
            for head in self.heads:
                head.weight.mul_(0.1)
                head.bias.zero_()

    @classmethod
    def from_config(cls, config: ManeuverNetConfig | Mapping[str, Any], vehicle: Vehicle | None = None) -> "ManeuverNet":
        cfg = config if isinstance(config, ManeuverNetConfig) else ManeuverNetConfig.from_dict(config)
        return cls(**asdict(cfg), vehicle=vehicle)

    @classmethod
    def default(cls, device: str | torch.device = "cpu") -> "ManeuverNet":
        """The bundled trained network (``nnwarmstart/data/maneuver_default.pt``), in eval mode."""
        if not DEFAULT_MANEUVER_WEIGHTS.is_file():
            raise CheckpointError(f"bundled maneuver weights {DEFAULT_MANEUVER_WEIGHTS} are missing; produce them "
                                  "with `nnws train-maneuver --out runs/maneuver` and copy runs/maneuver/best.pt there")
        return load_maneuver_model(DEFAULT_MANEUVER_WEIGHTS, device=device)

    @property
    def depth(self) -> int:
        return self.config.depth

    @property
    def patterns(self) -> tuple[tuple[int, ...], ...]:
        """The direction patterns of the hypotheses, in the order of the heads and score logits."""
        return self.config.patterns

    def init_encoder_from(self, forward: nn.Module) -> None:
        """Copy the map encoder of a forward :class:`~nnwarmstart.network.PlannerNet` of the same width,
        patch and hidden size (the windows read alike; only where the car sits differs). A forward network
        without the SDF channel gives its occupancy weights; this network's SDF weights then start at 0."""
        try:
            state = dict(forward.map_encoder.state_dict())
            first = self.map_encoder[0].weight
            if state["0.weight"].shape[1] < first.shape[1]:
                grown = torch.zeros_like(first)
                grown[:, :state["0.weight"].shape[1]] = state["0.weight"]
                state["0.weight"] = grown
            self.map_encoder.load_state_dict(state)
        except (AttributeError, RuntimeError) as exc:
            raise InputError(f"cannot take the map encoder of {type(forward).__name__}: {str(exc).splitlines()[0]}") from exc

    # ------------------------------------------------------------------ forward
    def _pose_features(self, goal: torch.Tensor, kappa0: torch.Tensor) -> torch.Tensor:
        return torch.stack([goal[:, 0] / HALF_WINDOW, goal[:, 1] / HALF_WINDOW, torch.sin(goal[:, 2]),
                            torch.cos(goal[:, 2]), kappa0 / self.vehicle.kappa_max], 1)

    def _features(self, maps: torch.Tensor, pose: torch.Tensor, fast: bool) -> torch.Tensor:
        if fast:
            return _run_layers(self.trunk, torch.cat([self._encode_maps(maps), _run_layers(self.pose_encoder, pose)], 1))
        return self.trunk(torch.cat([self.map_encoder(maps), self.pose_encoder(pose)], 1))

    def forward(self, batch: Mapping[str, Any],
                detach: tuple[int, ...] = ()) -> tuple[list[torch.Tensor], list[torch.Tensor], torch.Tensor]:
        """Per pattern the control points (B, S, N, 2) of its segments and its nodes (B, S + 1, 3), in the
        start frame, and the score logits (B, len(patterns)). Differentiable; the heads of the patterns of
        index ``detach`` read the trunk's features detached (their loss trains the head alone)."""
        for key in ("occupied", "goal", "kappa0") + (("sdf",) if self.config.use_sdf else ()):
            if key not in batch:
                raise InputError(f"batch lacks '{key}'")
        goal, kappa0 = batch["goal"], batch["kappa0"]
        if not isinstance(goal, torch.Tensor) or goal.ndim != 2 or goal.shape[1] != 3:
            raise ShapeError(f"goal must be a tensor of shape (B, 3), got {getattr(goal, 'shape', type(goal).__name__)}")
        ref = next(self.parameters())
        b = goal.shape[0]
        if not isinstance(kappa0, torch.Tensor) or tuple(kappa0.shape) != (b,):
            raise ShapeError(f"kappa0 must be a tensor of shape ({b},)")
        channels = [batch["occupied"].to(ref.device, ref.dtype)]
        if self.config.use_sdf:
            channels.append(torch.tanh(batch["sdf"].to(ref.device, ref.dtype) / SDF_SCALE))
        maps = torch.stack(channels, 1)
        if tuple(maps.shape[2:]) != (LOCAL_SIZE, LOCAL_SIZE) or maps.shape[0] != b:
            raise ShapeError(f"maps must have shape (B, {LOCAL_SIZE}, {LOCAL_SIZE}), got {tuple(maps.shape[1:])}")
        goal, kappa0 = goal.to(ref.device, ref.dtype), kappa0.to(ref.device, ref.dtype)
        trunk = self._features(maps, self._pose_features(goal, kappa0), fast=False)
        ctrls, nodes = [], []
        for k, (pattern, head) in enumerate(zip(self.patterns, self.heads)):
            c, n = segment_control_points(head(trunk.detach() if k in detach else trunk), goal, kappa0, pattern,
                                          self.depth)
            ctrls.append(c)
            nodes.append(n)
        return ctrls, nodes, self.score_head(trunk)

    # ------------------------------------------------------------------ inference
    def propose(self, grid: OccupancyGrid, start: Pose, goal: Pose, top: int | None = None,
                max_cusps: int | None = None) -> list[tuple[Maneuver, float]]:
        """The maneuvers of all patterns (``top``: of the ``top`` best-scored only, which saves building the
        others; ``max_cusps``: of the patterns with at most that many cusps only) from ``start`` to ``goal``
        (``grid``'s frame, any resolution and rotation) as ``(maneuver, score)``, best score first (score:
        the probability that it is feasible); empty when the goal lies outside the centred window. One
        inference on :func:`centred_window`; the tree curves are built in float64 so every maneuver meets the
        start and the goal exactly. Safe to
        call from several threads at once (no state changes)."""
        if not isinstance(start, Pose) or not isinstance(goal, Pose):
            raise InputError("start and goal must be Pose objects")
        if top is not None and (isinstance(top, bool) or not isinstance(top, int) or top < 1):
            raise InputError(f"top must be None or an integer >= 1, got {top!r}")
        if max_cusps is not None and (isinstance(max_cusps, bool) or not isinstance(max_cusps, int) or max_cusps < 1):
            raise InputError(f"max_cusps must be None or an integer >= 1, got {max_cusps!r}")
        g = goal.relative_to(start)
        if not goal_in_window((g.x, g.y)):
            return []
        window = centred_window(grid, start)
        with torch.inference_mode():
            maps = self._window_maps(window)
            ref = next(self.parameters())
            gt = torch.tensor([[g.x, g.y, g.theta]], dtype=ref.dtype, device=ref.device)
            kt = torch.tensor([float(start.kappa)], dtype=ref.dtype, device=ref.device)
            trunk = self._features(maps, self._pose_features(gt, kt), fast=True)
            logits = self.score_head(trunk)[0].double().cpu().numpy()
            order = np.argsort(-logits, kind="stable")
            if max_cusps is not None:
                order = order[[len(self.patterns[int(k)]) - 1 <= max_cusps for k in order]]
            order = order[:top]
            raws = {int(k): self.heads[int(k)](trunk).double().cpu().numpy() for k in order}
        g64 = np.array([[g.x, g.y, g.theta]])
        k64 = np.array([float(start.kappa)])
        degree = tree_degree(self.depth)
        out = []
        for k in order:
            pattern = self.patterns[int(k)]
            ctrl, _ = segment_control_points(raws[int(k)], g64, k64, pattern, self.depth)
            segs = tuple(Segment(BSplinePath(ctrl[0, i], degree).transformed(start), d) for i, d in enumerate(pattern))
            out.append((Maneuver(segs), float(0.5 * (1.0 + math.tanh(0.5 * logits[k])))))  # sigmoid, any logit
        return out


# ---------------------------------------------------------------------- more patterns
def _donor(pattern: tuple[int, ...], have: tuple[tuple[int, ...], ...]) -> int:
    """Index of the pattern of ``have`` that is the longest prefix of ``pattern`` (the first when none is)."""
    best, size = 0, 0
    for k, p in enumerate(have):
        if len(p) > size and tuple(pattern[:len(p)]) == p:
            best, size = k, len(p)
    return best


def grow_patterns(source: ManeuverNet, patterns: Any) -> ManeuverNet:
    """A :class:`ManeuverNet` with ``patterns`` (which must include all of ``source``'s), starting from
    ``source``'s weights: the map and pose encoders, the trunk, the heads and score rows of ``source``'s
    patterns copied; the head of a new pattern takes, from the head of the longest of ``source``'s patterns
    that begins it (the first pattern when none does), the rows of its first cusps and of its first segments
    and their score row, and starts its other cusps and segments from small random weights (as a fresh head:
    at their priors, ``phi`` near 0). In train mode, on ``source``'s device."""
    if not isinstance(source, ManeuverNet):
        raise InputError(f"source must be a ManeuverNet, got {type(source).__name__}")
    cfg = ManeuverNetConfig(**{**asdict(source.config), "patterns": patterns})
    missing = [p for p in source.patterns if p not in cfg.patterns]
    if missing:
        raise InputError(f"the grown patterns {cfg.patterns} lack the source's {missing}")
    ref = next(source.parameters())
    model = ManeuverNet.from_config(cfg, vehicle=source.vehicle).to(ref.device, ref.dtype)
    state = {k: v for k, v in source.state_dict().items() if not k.startswith(("heads.", "score_head."))}
    model.load_state_dict(state, strict=False)
    n_phi = n_outputs(source.depth)
    with torch.no_grad():
        for k, pattern in enumerate(cfg.patterns):
            new = model.heads[k]
            if pattern in source.patterns:
                j = source.patterns.index(pattern)
                new.load_state_dict(source.heads[j].state_dict())
            else:
                j = _donor(pattern, source.patterns)
                old, c_old, c_new = source.heads[j], len(source.patterns[j]) - 1, len(pattern) - 1
                c, s = min(c_old, c_new), min(c_old, c_new) + 1
                for lo_new, lo_old, n in ((0, 0, 4 * c), (4 * c_new, 4 * c_old, s * n_phi)):
                    new.weight[lo_new:lo_new + n] = old.weight[lo_old:lo_old + n]
                    new.bias[lo_new:lo_new + n] = old.bias[lo_old:lo_old + n]
            model.score_head.weight[k] = source.score_head.weight[j]
            model.score_head.bias[k] = source.score_head.bias[j]
    return model.train()


# ---------------------------------------------------------------------- checkpoints
def save_maneuver_model(path: str | Path, model: ManeuverNet, meta: Mapping[str, Any] | None = None,
                        optimizer: torch.optim.Optimizer | None = None) -> Path:
    """Write ``model`` as a checkpoint (the planner checkpoint format, ``meta["kind"] = "maneuver"``)."""
    info = dict(meta or {})
    info["kind"] = KIND
    return save_checkpoint(path, model, info, optimizer)


def load_maneuver_model(path: str | Path, device: str | torch.device = "cpu") -> ManeuverNet:
    """A :class:`ManeuverNet` from a checkpoint (loaded with ``weights_only=True``), in eval mode; a
    checkpoint of another network raises :class:`CheckpointError`."""
    data = load_checkpoint(path)
    if data["meta"].get("kind") != KIND:
        raise CheckpointError(f"{path} is not a maneuver network checkpoint (kind {data['meta'].get('kind')!r})")
    try:
        cfg = ManeuverNetConfig.from_dict(data["network"])
    except (InputError, TypeError) as exc:
        raise CheckpointError(f"checkpoint {path} describes an unknown maneuver network: {exc}") from exc
    model = ManeuverNet.from_config(cfg, vehicle=data["vehicle"])
    try:
        model.load_state_dict(data["state_dict"], strict=True)
    except (RuntimeError, KeyError, TypeError) as exc:
        raise CheckpointError(f"weights in {path} do not fit the stored maneuver network {asdict(cfg)}: "
                              f"{str(exc).splitlines()[0]}") from exc
    return model.to(device).eval()


__all__ = ["CENTRE_SHIFT", "DEFAULT_MANEUVER_WEIGHTS", "HALF_TURN_TIE", "HALF_WINDOW", "PATTERNS",
           "ManeuverNet", "ManeuverNetConfig", "alternating_patterns", "centred_frame", "centred_window",
           "cusp_priors", "goal_in_window", "grow_patterns", "load_maneuver_model", "prior_turn",
           "save_maneuver_model", "segment_control_points"]
