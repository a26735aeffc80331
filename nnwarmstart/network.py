"""The planner network: (local map, start curvature, goal) -> tree outputs ``phi`` -> B-spline control points.

A small CNN replaces the paper's 10.5 M-parameter network (docs/design.md §5): a strided "patchify" convolution
turns the 128 x 128 map into 32 x 32 cells of 0.8 m at once, three stride-2 convolutions bring it to
4 x 4, and one dense layer summarises it; a pose MLP encodes the goal and the start curvature; the
fused features give ``2 * (2**D - 1)`` tanh outputs that :func:`nnwarmstart.bspline.tree_control_points`
turns into control points (docs/design.md §4). Everything downstream of the encoder is the shared, differentiable
core geometry, so training backpropagates the path loss straight into the weights.

Hypotheses: with ``NetConfig.hypotheses = K > 1`` one forward pass gives K sets of tree outputs
and K score logits. Everything up to the head's last hidden layer is shared; the head's last layer is one
``Linear(hidden // 2, K * 2(2**D - 1))`` (hypothesis ``k`` owns rows ``k * n .. (k + 1) * n - 1``) and the
score head one ``Linear(hidden // 2, K)``, so K hypotheses cost two slightly wider matrix products, not K
networks. The score is a logit of the probability that the hypothesis is feasible (trained against the
SDF judge, see :func:`nnwarmstart.losses.hypothesis_loss`). A K = 1 network is exactly the network of
before (same modules, same state_dict keys, no score head); its single hypothesis gets the uninformative
score logit 0 (probability 0.5). ``forward(batch)`` returns the best-scored hypothesis' ``phi`` for any K
(the K = 1 output unchanged), ``forward(batch, hypotheses=True)`` all of them with their logits.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from .bspline import BSplinePath, n_outputs, tree_control_points
from .checkpoint_format import load_checkpoint
from .errors import CheckpointError, InputError, ShapeError
from .footprint import Vehicle
from .geometry import Pose
from .grid import LOCAL_RESOLUTION, LOCAL_SIZE, OccupancyGrid, require_local_window

#: Where ``PlannerNet.default()`` looks for the bundled weights.
DEFAULT_WEIGHTS = Path(__file__).resolve().parent / "data" / "planner_default.pt"

#: Scales of the pose inputs: goal x and y by the window's length and half width [m]; kappa0 by kappa_max.
GOAL_SCALE = (LOCAL_SIZE * LOCAL_RESOLUTION, LOCAL_SIZE * LOCAL_RESOLUTION / 2.0)
#: The SDF channel is ``tanh(sdf / SDF_SCALE)``: detail near obstacles, saturated far away [m].
SDF_SCALE = 2.0


@dataclass(frozen=True)
class NetConfig:
    """Architecture of :class:`PlannerNet`.

    ``depth``: tree depth D (``2**D + 4`` control points). ``width``: channels of the first convolution
    (the next ones have width, 2 width, 4 width). ``hidden``: size of the map summary and of the fused
    layer. ``use_sdf``: feed the signed distance field as a second map channel. ``patch``: stride of the
    first ("patchify") convolution, 4 -> 32 x 32 cells of 0.8 m. ``hypotheses``: K, paths (and scores)
    per inference (1 = a single path, no score head: the network of before).
    """

    depth: int = 3
    width: int = 32
    hidden: int = 256
    use_sdf: bool = True
    patch: int = 4
    hypotheses: int = 1

    def __post_init__(self) -> None:
        for name in ("depth", "width", "hidden", "patch", "hypotheses"):
            value = getattr(self, name)
            if not isinstance(value, (int, np.integer)) or isinstance(value, bool) or value < 1:
                raise InputError(f"NetConfig.{name} must be a positive integer, got {value!r}")
        if LOCAL_SIZE % (self.patch * 8):
            raise InputError(f"NetConfig.patch must divide {LOCAL_SIZE // 8}, got {self.patch}")
        if not isinstance(self.use_sdf, bool):
            raise InputError(f"NetConfig.use_sdf must be a bool, got {self.use_sdf!r}")

    @classmethod
    def from_dict(cls, values: Mapping[str, Any]) -> "NetConfig":
        """From a mapping (a config file section); unknown keys raise :class:`InputError`."""
        return config_from_dict(cls, values, "network")


def config_from_dict(cls: Any, values: Mapping[str, Any], what: str) -> Any:
    """The dataclass ``cls`` from a mapping; keys that are not its fields raise :class:`InputError`."""
    known = {f.name for f in fields(cls)}
    unknown = set(values) - known
    if unknown:
        raise InputError(f"unknown {what} setting(s) {sorted(unknown)}; known: {sorted(known)}")
    return cls(**dict(values))

def build_map_encoder(channels: int, width: int, patch: int, hidden: int) -> nn.Sequential:
    """The map encoder of the project's networks: a strided "patchify" convolution (``patch`` x ``patch``
    cells at once), three stride-2 convolutions of ``width``, ``2 width`` and ``4 width`` channels and one
    dense layer to ``hidden`` features, for ``channels`` map channels of the 128 x 128 window."""
    w, cells = width, LOCAL_SIZE // (patch * 8)
    return nn.Sequential(
        nn.Conv2d(channels, w, patch, patch), nn.ReLU(),
        nn.Conv2d(w, w, 3, 2, 1), nn.ReLU(),
        nn.Conv2d(w, 2 * w, 3, 2, 1), nn.ReLU(),
        nn.Conv2d(2 * w, 4 * w, 3, 2, 1), nn.ReLU(),
        nn.Flatten(), nn.Linear(4 * w * cells * cells, hidden), nn.ReLU(),
    )


class MapEncoding:
    """What a network with a :func:`build_map_encoder` encoder (``self.map_encoder``) and a config with
    ``patch`` and ``use_sdf`` shares: the window's map channels and the fast CPU encoder for inference."""

    map_encoder: nn.Sequential
    config: Any

    def _window_maps(self, grid: OccupancyGrid) -> torch.Tensor:
        """The map channels (1, C, 128, 128) of one local window, on the network's device and dtype: the
        occupancy and, with ``use_sdf``, ``tanh(sdf / SDF_SCALE)``."""
        require_local_window(grid)
        ref = next(self.parameters())  # type: ignore[attr-defined]
        occ = torch.from_numpy(grid.occupied.astype(np.float32)).to(ref.device, ref.dtype)
        if self.config.use_sdf:
            sdf = torch.from_numpy(np.asarray(grid.sdf, dtype=np.float32)).to(ref.device, ref.dtype)
            return torch.stack([occ, torch.tanh(sdf / SDF_SCALE)], 0)[None]
        return occ[None, None]

    def _encode_maps(self, maps: torch.Tensor) -> torch.Tensor:
        """The map encoder for inference: :meth:`_encode_map_fast` where it serves, else the layers."""
        return self._encode_map_fast(maps) if self._fast_map_ok(maps) else _run_layers(self.map_encoder, maps)

    def _fast_map_ok(self, maps: torch.Tensor) -> bool:
        """Whether :meth:`_encode_map_fast` serves ``maps``: float32 on the CPU, in inference mode, with the
        encoder :meth:`__init__` builds."""
        return (maps.device.type == "cpu" and maps.dtype == torch.float32 and torch.is_inference_mode_enabled()
                and len(self.map_encoder) == 11 and maps.shape[-1] % self.config.patch == 0)

    def _encode_map_fast(self, maps: torch.Tensor) -> torch.Tensor:
        """The map encoder for CPU inference: the patchify convolution (kernel = stride) as one matrix
        product over the patches, the next convolutions in channels-last memory (oneDNN's fast layout for
        these small maps; the weights converted once per weights version). Same layers, other kernels:
        the values of the module forward to float32 rounding."""
        enc, p = self.map_encoder, self.config.patch
        first = enc[0]
        b, c, h, w = maps.shape
        rows, cols, width = h // p, w // p, first.out_channels
        patches = maps.reshape(b, c, rows, p, cols, p).permute(0, 2, 4, 1, 3, 5).reshape(b * rows * cols, c * p * p)
        x = torch.addmm(first.bias, patches, first.weight.reshape(width, c * p * p).t())
        x = torch.relu_(x).reshape(b, rows, cols, width).permute(0, 3, 1, 2)  # NCHW, channels-last memory
        for conv, weight in zip((enc[2], enc[4], enc[6]), self._channels_last_weights()):
            x = torch.relu_(F.conv2d(x, weight, conv.bias, conv.stride, conv.padding))
        return torch.relu_(F.linear(x.flatten(1), enc[9].weight, enc[9].bias))

    def _channels_last_weights(self) -> tuple[torch.Tensor, ...]:
        """Channels-last copies of the 2nd-4th convolutions' weights, rebuilt when a weight changes (another
        tensor, or an in-place update: an optimizer step or ``load_state_dict``, which bump its version)."""
        convs = (self.map_encoder[2], self.map_encoder[4], self.map_encoder[6])
        key = tuple((c.weight.data_ptr(), c.weight._version) for c in convs)
        cached = self.__dict__.get("_cl_weights")
        if cached is None or cached[0] != key:
            cached = (key, tuple(c.weight.detach().contiguous(memory_format=torch.channels_last) for c in convs))
            self.__dict__["_cl_weights"] = cached
        return cached[1]


def _as_map(x: Any, name: str, batch: int | None) -> torch.Tensor:
    if not isinstance(x, torch.Tensor):
        raise InputError(f"{name} must be a torch tensor, got {type(x).__name__}")
    if x.ndim != 3 or tuple(x.shape[1:]) != (LOCAL_SIZE, LOCAL_SIZE) or (batch is not None and x.shape[0] != batch):
        raise ShapeError(f"{name} must have shape (B, {LOCAL_SIZE}, {LOCAL_SIZE}), got {tuple(x.shape)}")
    return x


class PlannerNet(MapEncoding, nn.Module):
    """Map + start curvature + goal -> tree outputs ``phi`` (B, 2(2**D - 1)) in (-1, 1), or K hypotheses
    ``phi`` (B, K, 2(2**D - 1)) with score logits (B, K) (see the module docstring).

    Inputs follow the dataset contract: ``occupied`` (B, 128, 128) uint8/bool, ``sdf`` (B, 128, 128)
    float [m] (only when ``use_sdf``), ``goal`` (B, 3) x, y [m], theta [rad] in the start frame,
    ``kappa0`` (B,) [1/m]. The map window is the paper's (docs/design.md §2). ``vehicle``: the car the
    network plans for (its ``kappa_max`` scales ``kappa0``; checkpoints record it).
    """

    def __init__(self, depth: int = 3, width: int = 32, hidden: int = 256, use_sdf: bool = True, patch: int = 4,
                 hypotheses: int = 1, vehicle: Vehicle | None = None) -> None:
        super().__init__()
        self.config = NetConfig(depth, width, hidden, use_sdf, patch, hypotheses)
        if vehicle is not None and not isinstance(vehicle, Vehicle):
            raise InputError(f"vehicle must be a Vehicle, got {type(vehicle).__name__}")
        self.vehicle = vehicle or Vehicle()
        self.map_encoder = build_map_encoder(2 if use_sdf else 1, width, patch, hidden)
        self.pose_encoder = nn.Sequential(nn.Linear(5, 64), nn.ReLU(), nn.Linear(64, 64), nn.ReLU())
        self.head = nn.Sequential(
            nn.Linear(hidden + 64, hidden), nn.ReLU(),
            nn.Linear(hidden, hidden // 2), nn.ReLU(),
            nn.Linear(hidden // 2, hypotheses * n_outputs(depth)),
        )
        # K > 1 only: a K = 1 network keeps the modules (and state_dict keys) of before
        self.score_head = nn.Linear(hidden // 2, hypotheses) if hypotheses > 1 else None
        with torch.no_grad():  # start near phi = 0: the smooth naive tree path (docs/design.md §4)
            self.head[-1].weight.mul_(0.1)
            self.head[-1].bias.zero_()

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_config(cls, config: NetConfig | Mapping[str, Any], vehicle: Vehicle | None = None) -> "PlannerNet":
        """A fresh (randomly initialised) network of the given architecture."""
        cfg = config if isinstance(config, NetConfig) else NetConfig.from_dict(config)
        return cls(**asdict(cfg), vehicle=vehicle)

    @classmethod
    def default(cls, device: str | torch.device = "cpu") -> "PlannerNet":
        """The bundled trained network (``nnwarmstart/data/planner_default.pt``), in eval mode."""
        if not DEFAULT_WEIGHTS.is_file():
            raise CheckpointError(
                f"bundled weights {DEFAULT_WEIGHTS} are missing; produce them with "
                "`nnws train --config configs/default.yaml --out runs/default` and copy "
                f"runs/default/best.pt to {DEFAULT_WEIGHTS}")
        return load_model(DEFAULT_WEIGHTS, device=device)

    @property
    def depth(self) -> int:
        return self.config.depth

    @property
    def hypotheses(self) -> int:
        """K, hypotheses per inference."""
        return self.config.hypotheses

    @property
    def n_parameters(self) -> int:
        """Number of trainable parameters."""
        return sum(p.numel() for p in self.parameters() if p.requires_grad)

    # ------------------------------------------------------------------ inference
    def encode_inputs(self, batch: Mapping[str, Any]) -> tuple[torch.Tensor, torch.Tensor]:
        """Network inputs from a batch dict: map channels (B, C, 128, 128) and pose features (B, 5)."""
        for key in ("occupied", "goal", "kappa0") + (("sdf",) if self.config.use_sdf else ()):
            if key not in batch:
                raise InputError(f"batch lacks '{key}' (needs occupied, goal, kappa0{', sdf' if self.config.use_sdf else ''})")
        goal, kappa0 = batch["goal"], batch["kappa0"]
        if not isinstance(goal, torch.Tensor) or goal.ndim != 2 or goal.shape[1] != 3:
            raise ShapeError(f"goal must be a tensor of shape (B, 3), got {getattr(goal, 'shape', type(goal).__name__)}")
        b = goal.shape[0]
        if not isinstance(kappa0, torch.Tensor) or tuple(kappa0.shape) != (b,):
            raise ShapeError(f"kappa0 must be a tensor of shape ({b},), got {getattr(kappa0, 'shape', type(kappa0).__name__)}")
        ref = next(self.parameters())
        occ = _as_map(batch["occupied"], "occupied", b).to(ref.device, ref.dtype)
        channels = [occ]
        if self.config.use_sdf:
            sdf = _as_map(batch["sdf"], "sdf", b).to(ref.device, ref.dtype)
            channels.append(torch.tanh(sdf / SDF_SCALE))
        maps = torch.stack(channels, 1)
        return maps, self._pose_features(goal.to(ref.device, ref.dtype), kappa0.to(ref.device, ref.dtype))

    def _pose_features(self, goal: torch.Tensor, kappa0: torch.Tensor) -> torch.Tensor:
        """Pose features (B, 5) of ``goal`` (B, 3) and ``kappa0`` (B,), in the network's dtype."""
        return torch.stack([goal[:, 0] / GOAL_SCALE[0], goal[:, 1] / GOAL_SCALE[1], torch.sin(goal[:, 2]),
                            torch.cos(goal[:, 2]), kappa0 / self.vehicle.kappa_max], 1)

    def _infer(self, maps: torch.Tensor, pose: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``forward(..., hypotheses=True)`` on encoded inputs for inference (under ``torch.inference_mode``):
        the same layers called as functions rather than through the modules (one scenario's forward is
        small enough that module dispatch is a tenth of it); on the CPU the map encoder runs as
        :meth:`_encode_map_fast`, which gives the same values to float32 rounding (about 1e-7)."""
        encoded = self._encode_maps(maps)
        features = torch.cat([encoded, _run_layers(self.pose_encoder, pose)], 1)
        if self.score_head is None:
            phi = torch.tanh(_run_layers(self.head, features))
            return phi[:, None], phi.new_zeros(phi.shape[0], 1)
        trunk = _run_layers(self.head[:-1], features)
        last = self.head[-1]
        phi = torch.tanh(F.linear(trunk, last.weight, last.bias)).reshape(trunk.shape[0], self.hypotheses,
                                                                          n_outputs(self.depth))
        return phi, F.linear(trunk, self.score_head.weight, self.score_head.bias)

    def forward(self, batch: Mapping[str, Any], hypotheses: bool = False) -> Any:
        """Tree outputs ``phi`` (B, 2(2**D - 1)) in (-1, 1) of the best-scored hypothesis (the only one
        when K = 1); with ``hypotheses=True`` the pair ``phi`` (B, K, 2(2**D - 1)), score logits (B, K)."""
        maps, pose = self.encode_inputs(batch)
        features = torch.cat([self.map_encoder(maps), self.pose_encoder(pose)], 1)
        if self.score_head is None:
            phi = torch.tanh(self.head(features))
            if not hypotheses:
                return phi
            return phi[:, None], phi.new_zeros(phi.shape[0], 1)
        trunk = self.head[:-1](features)
        phi = torch.tanh(self.head[-1](trunk)).reshape(trunk.shape[0], self.hypotheses, n_outputs(self.depth))
        logits = self.score_head(trunk)
        if hypotheses:
            return phi, logits
        best = logits.argmax(1)
        return torch.gather(phi, 1, best[:, None, None].expand(-1, 1, phi.shape[-1]))[:, 0]

    def hypothesis_control_points(self, batch: Mapping[str, Any], phi: torch.Tensor) -> torch.Tensor:
        """Control points (B, K, 2**D + 4, 2) of hypotheses ``phi`` (B, K, 2(2**D - 1)); differentiable."""
        if phi.ndim != 3:
            raise ShapeError(f"phi must have shape (B, K, {n_outputs(self.depth)}), got {tuple(phi.shape)}")
        k = phi.shape[1]
        goal = batch["goal"].to(phi.device, phi.dtype)[:, None].expand(-1, k, -1)
        kappa0 = batch["kappa0"].to(phi.device, phi.dtype)[:, None].expand(-1, k)
        return tree_control_points(goal, kappa0, phi, self.depth)

    def hypotheses_of(self, batch: Mapping[str, Any], goal: np.ndarray | None = None,
                      kappa0: np.ndarray | None = None) -> list[list[tuple[BSplinePath, float]]]:
        """Per scenario of the batch, its K hypotheses as ``(path, score)``, best score first (score: the
        sigmoid probability that the path is feasible; 0.5 for a K = 1 network). The tree construction
        runs in float64 on the network's outputs, as in :meth:`plan_local`, so a scenario's hypotheses
        here equal those of :meth:`plan_hypotheses` (to float32 rounding of the network). ``goal`` (B, 3)
        and ``kappa0`` (B,) in float64 replace the batch's float32 copies in that construction, so every
        path ends exactly at the goal (the network still reads the float32 inputs)."""
        with torch.inference_mode():
            phi, logits = self._infer(*self.encode_inputs(batch))
        goal = batch["goal"].double().cpu().numpy() if goal is None else np.asarray(goal, dtype=np.float64)
        kappa0 = batch["kappa0"].double().cpu().numpy() if kappa0 is None else np.asarray(kappa0, dtype=np.float64)
        return self._rank(phi, logits, goal, kappa0)

    def _rank(self, phi: torch.Tensor, logits: torch.Tensor, goal: np.ndarray,
              kappa0: np.ndarray) -> list[list[tuple[BSplinePath, float]]]:
        """Per scenario, its hypotheses ``phi`` (B, K, n) built in float64 from ``goal`` (B, 3) and ``kappa0``
        (B,) and ranked by ``logits`` (B, K)."""
        phi_np = phi.double().cpu().numpy()
        logits_np = logits.double().cpu().numpy()
        k = phi_np.shape[1]
        ctrl = tree_control_points(np.repeat(goal[:, None], k, 1), np.repeat(kappa0[:, None], k, 1), phi_np, self.depth)
        return [_ranked(c, s) for c, s in zip(ctrl, logits_np)]

    def control_points(self, batch: Mapping[str, Any], phi: torch.Tensor | None = None) -> torch.Tensor:
        """Control points (B, 2**D + 4, 2) in the start frame; differentiable in the weights (or ``phi``)."""
        phi = self(batch) if phi is None else phi
        goal = batch["goal"].to(phi.device, phi.dtype)
        return tree_control_points(goal, batch["kappa0"].to(phi.device, phi.dtype), phi, self.depth)

    def paths(self, batch: Mapping[str, Any]) -> list[BSplinePath]:
        """One :class:`BSplinePath` per scenario of the batch, in the start frame (no gradient)."""
        with torch.inference_mode():
            ctrl = self.control_points(batch).double().cpu().numpy()
        return [BSplinePath(c) for c in ctrl]

    def plan_local(self, grid: OccupancyGrid, goal: Pose, kappa0: float = 0.0) -> BSplinePath:
        """Single inference: the path for one local window ``grid`` (the paper's 128 x 128 at 0.2 m, start
        frame) from the origin with start curvature ``kappa0`` to ``goal`` (start frame). Safe to call from
        several threads at once; it runs on torch's process-wide intra-op threads (one scenario is too
        small to split: one thread takes 1.5 ms where two take 2.9 ms on the 2-core machine, see
        ``benchmarks/bench_network.py``), which :class:`nnwarmstart.Planner` sets once at construction."""
        # thread-safe: no state changes here (torch's thread count is the process's; Planner sets it once,
        # see PlannerOptions.torch_threads), so one network may serve several threads at once
        with torch.inference_mode():
            phi_all, logits = self._infer(*self._single_inputs(grid, goal, kappa0))
            phi = phi_all[0, int(logits[0].argmax())].double().cpu().numpy()
        ctrl = tree_control_points(np.array([goal.x, goal.y, goal.theta]), np.float64(kappa0), phi, self.depth)
        return BSplinePath(ctrl)

    def plan_hypotheses(self, grid: OccupancyGrid, goal: Pose, kappa0: float = 0.0) -> list[tuple[BSplinePath, float]]:
        """Single inference of all K hypotheses for one local window (as :meth:`plan_local`): ``(path,
        score)`` pairs, best score first; score = sigmoid probability that the path is feasible (0.5, no
        information, for a K = 1 network). The first path is the one :meth:`plan_local` returns."""
        with torch.inference_mode():
            phi, logits = self._infer(*self._single_inputs(grid, goal, kappa0))
        return self._rank(phi, logits, np.array([[goal.x, goal.y, goal.theta]]), np.array([float(kappa0)]))[0]

    def _single_inputs(self, grid: OccupancyGrid, goal: Pose, kappa0: float) -> tuple[torch.Tensor, torch.Tensor]:
        """:meth:`encode_inputs` of :meth:`_single_batch` without the batch dict: the same values, built
        straight from the window's arrays."""
        if not isinstance(goal, Pose):
            raise InputError(f"goal must be a Pose, got {type(goal).__name__}")
        maps = self._window_maps(grid)
        ref = next(self.parameters())
        g = torch.tensor([[goal.x, goal.y, goal.theta]], dtype=torch.float32).to(ref.device, ref.dtype)
        k0 = torch.tensor([float(kappa0)], dtype=torch.float32).to(ref.device, ref.dtype)
        return maps, self._pose_features(g, k0)

    def _single_batch(self, grid: OccupancyGrid, goal: Pose, kappa0: float) -> dict[str, torch.Tensor]:
        require_local_window(grid)
        if not isinstance(goal, Pose):
            raise InputError(f"goal must be a Pose, got {type(goal).__name__}")
        batch = {
            "occupied": torch.from_numpy(grid.occupied.astype(np.uint8))[None],
            "goal": torch.tensor([[goal.x, goal.y, goal.theta]], dtype=torch.float32),
            "kappa0": torch.tensor([float(kappa0)], dtype=torch.float32),
        }
        if self.config.use_sdf:
            batch["sdf"] = torch.from_numpy(np.asarray(grid.sdf, dtype=np.float32))[None]
        return batch


def _run_layers(layers: nn.Sequential, x: torch.Tensor) -> torch.Tensor:
    """``layers(x)`` for inference: each Conv2d, Linear, ReLU and Flatten as the function its module calls
    (a ReLU in place on the output of the layer before it, never on the caller's ``x``), any other module
    through its own call."""
    fresh = False
    for m in layers:
        if isinstance(m, nn.Conv2d) and m.padding_mode == "zeros":
            x, fresh = F.conv2d(x, m.weight, m.bias, m.stride, m.padding, m.dilation, m.groups), True
        elif isinstance(m, nn.Linear):
            x, fresh = F.linear(x, m.weight, m.bias), True
        elif isinstance(m, nn.ReLU):
            x = torch.relu_(x) if fresh else torch.relu(x)
        elif isinstance(m, nn.Flatten):
            x = x.flatten(m.start_dim, m.end_dim)
        else:
            x, fresh = m(x), False
    return x


def _ranked(ctrl: np.ndarray, logits: np.ndarray) -> list[tuple[BSplinePath, float]]:
    """Hypotheses ``ctrl`` (K, N, 2) with score logits (K,) as ``(path, sigmoid(logit))``, best first. The
    order is by logit (probabilities of large logits round to equal values), ties lower index first, so
    the first is the argmax of :meth:`PlannerNet.forward`."""
    order = np.argsort(-logits, kind="stable")
    prob = 1.0 / (1.0 + np.exp(-logits))
    return [(BSplinePath(ctrl[k]), float(prob[k])) for k in order]


# ---------------------------------------------------------------------- checkpoints
def load_model(path: str | Path, device: str | torch.device = "cpu", expect: Mapping[str, Any] | None = None) -> Any:
    """A :class:`PlannerNet` from a checkpoint, in eval mode. ``expect`` (a network config) must match
    the stored architecture, else :class:`CheckpointError`."""
    data = load_checkpoint(path)
    return model_from_checkpoint(data, path, device, expect)


def model_from_checkpoint(data: Mapping[str, Any], path: str | Path, device: str | torch.device = "cpu",
                          expect: Mapping[str, Any] | None = None) -> Any:
    """Build the network a loaded checkpoint describes (for its recorded vehicle) and fill in its weights."""
    try:
        cfg = NetConfig.from_dict(data["network"])
    except (InputError, TypeError) as exc:
        raise CheckpointError(f"checkpoint {path} describes an unknown network: {exc}") from exc
    if expect is not None:
        want = asdict(NetConfig.from_dict(expect))
        diff = {k: (v, want[k]) for k, v in asdict(cfg).items() if want[k] != v}
        if diff:
            raise CheckpointError(f"checkpoint {path} does not match the configured network "
                                  + ", ".join(f"{k}: stored {a!r}, configured {b!r}" for k, (a, b) in diff.items()))
    vehicle = data.get("vehicle", Vehicle())
    model = PlannerNet.from_config(cfg, vehicle=vehicle if isinstance(vehicle, Vehicle) else Vehicle())
    try:
        model.load_state_dict(data["state_dict"], strict=True)
    except (RuntimeError, KeyError, TypeError) as exc:
        raise CheckpointError(f"weights in {path} do not fit the stored network {asdict(cfg)}: "
                              f"{str(exc).splitlines()[0]}") from exc
    return model.to(device).eval()
