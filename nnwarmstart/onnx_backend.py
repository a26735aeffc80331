"""ONNX export of the planner network and an onnxruntime backend that plans without torch.

Deployments run the network under ONNX Runtime (or TensorRT built from ONNX) and often ship without
torch. :func:`export_onnx` writes one graph that holds the network *and* the tree construction of
:func:`nnwarmstart.bspline.tree_control_points` (docs/design.md §4), so the model maps

    occupied (B, 128, 128) float32 0/1, sdf (B, 128, 128) float32 [m] (only when the network uses it),
    goal (B, 3) float32 x [m], y [m], theta [rad] in the start frame, kappa0 (B,) float32 [1/m]
    -> control_points (B, 2**D + 4, 2) float32 [m] in the start frame, phi (B, 2(2**D - 1)) tanh outputs
       (both of the best-scored hypothesis), hypotheses (B, K, 2**D + 4, 2) float32 [m] (all K),
       scores (B, K) float32 score logits (0 for a K = 1 network)

with a dynamic batch size. The signed distance field is an input (computed by
:attr:`OccupancyGrid.sdf` with scipy, as for the torch network): an exact Euclidean distance transform
has no ONNX operator. The model's metadata records the opset, the exporter, the network config, the
number of hypotheses K, the vehicle the network was trained for (its ``kappa_max`` scales the pose
inputs), the local window and the weights' digest. Models exported before the hypotheses (two outputs,
no ``vehicle`` entry) still load: K = 1, and the default car with the recorded ``kappa_max``.

:class:`OnnxNetwork` offers the interface :class:`nnwarmstart.Planner` calls on a
:class:`~nnwarmstart.network.PlannerNet` (``plan_local``, ``paths``, ``config``, ``depth``) on top of an
``onnxruntime.InferenceSession``. This module imports torch only inside :func:`export_onnx`: the
planning path (window, spline, refiner) stays torch-free.
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import json
import os
import tempfile
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from .bspline import BSplinePath, end_control_points, tree_degree
from .errors import CheckpointError, InputError, ShapeError
from .footprint import Vehicle
from .geometry import Pose
from .grid import LOCAL_REAR, LOCAL_RESOLUTION, LOCAL_SIZE, OccupancyGrid, require_local_window

#: Opset written by :func:`export_onnx` unless asked otherwise (onnxruntime >= 1.16 runs it).
DEFAULT_OPSET = 17
#: Names of the graph's inputs and outputs.
INPUTS = ("occupied", "sdf", "goal", "kappa0")
OUTPUTS = ("control_points", "phi", "hypotheses", "scores")
#: ``metadata_props`` key prefix of everything nnwarmstart writes into a model.
META_PREFIX = "nnwarmstart."


@dataclass(frozen=True)
class OnnxModelInfo:
    """What an exported model declares about itself (its ``metadata_props``).

    ``depth``: tree depth D; ``degree``: spline degree of the control points; ``use_sdf``: the model
    takes the ``sdf`` input; ``kappa_max`` [1/m]: the vehicle limit the network scales ``kappa0`` by;
    ``opset``: ONNX opset of the default domain; ``exporter``: which torch exporter wrote it;
    ``window``: (cells, resolution [m], rear [m]) of the local map the network was trained on;
    ``hypotheses``: K; ``vehicle``: the car the network was trained for.
    """

    depth: int
    degree: int
    use_sdf: bool
    kappa_max: float
    opset: int
    exporter: str
    window: tuple[int, float, float]
    weights_sha256: str = ""
    hypotheses: int = 1
    vehicle: Vehicle = Vehicle()


def export_onnx(network: Any, path: str | Path, opset: int = DEFAULT_OPSET, dynamo: bool = False,
                weights_source: str = "") -> Path:
    """Write ``network`` (a :class:`~nnwarmstart.network.PlannerNet`) with its tree construction to ``path``.

    ``dynamo=False`` uses torch's TorchScript-tracing exporter (robust for this fixed graph, the
    default); ``dynamo=True`` the ``torch.export`` based one (needs onnxscript). The batch axis is
    dynamic either way. ``weights_source`` (e.g. the checkpoint path) goes into the metadata. Returns
    ``path``. Raises :class:`InputError` for anything but a PlannerNet and :class:`CheckpointError`
    when the exporter fails or the written model does not pass ``onnx.checker``.
    """
    import onnx
    import torch

    from .network import PlannerNet

    if not isinstance(network, PlannerNet):
        raise InputError(f"network must be a PlannerNet, got {type(network).__name__}")
    if not isinstance(opset, int) or isinstance(opset, bool) or not 13 <= opset <= 23:
        raise InputError(f"opset must be an integer in [13, 23], got {opset!r}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    use_sdf = network.config.use_sdf
    names = [n for n in INPUTS if use_sdf or n != "sdf"]

    class _Graph(torch.nn.Module):
        def __init__(self, net: PlannerNet) -> None:
            super().__init__()
            self.net = net

        def forward(self, *inputs: torch.Tensor) -> tuple[torch.Tensor, ...]:
            batch = dict(zip(names, inputs))
            phi_all, logits = self.net(batch, hypotheses=True)
            hyp = self.net.hypothesis_control_points(batch, phi_all)
            best = logits.argmax(1)
            index = best[:, None, None]
            phi = torch.gather(phi_all, 1, index.expand(-1, 1, phi_all.shape[-1]))[:, 0]
            ctrl = torch.gather(hyp.flatten(2), 1, index.expand(-1, 1, hyp.shape[2] * 2))[:, 0].reshape(-1, hyp.shape[2], 2)
            return ctrl, phi, hyp, logits

    net = copy.deepcopy(network).cpu().eval()  # leave the caller's module (device, training mode) alone
    graph = _Graph(net).eval()
    b = 2
    rng = np.random.default_rng(0)
    example = {"occupied": torch.zeros(b, LOCAL_SIZE, LOCAL_SIZE), "sdf": torch.ones(b, LOCAL_SIZE, LOCAL_SIZE),
               "goal": torch.tensor(rng.uniform([5, -5, -1], [20, 5, 1], (b, 3)), dtype=torch.float32),
               "kappa0": torch.zeros(b)}
    args = tuple(example[n] for n in names)
    batch_dim: dict[str, Any]
    try:
        if dynamo:
            dim = torch.export.Dim("batch", min=1, max=65536)
            batch_dim = {"inputs": tuple({0: dim} for _ in names)}
            program = torch.onnx.export(graph, args, None, input_names=names, output_names=list(OUTPUTS),
                                        opset_version=opset, dynamo=True, dynamic_shapes=batch_dim,
                                        external_data=False, verbose=False)
            program.save(str(path))
        else:
            axes = {n: {0: "batch"} for n in [*names, *OUTPUTS]}
            with warnings.catch_warnings():  # the shape checks of encode_inputs are constants of the trace
                warnings.simplefilter("ignore", torch.jit.TracerWarning)
                warnings.simplefilter("ignore", DeprecationWarning)  # torch 2.9+ flags the TorchScript exporter
                torch.onnx.export(graph, args, str(path), input_names=names, output_names=list(OUTPUTS),
                                  opset_version=opset, dynamic_axes=axes, dynamo=False, do_constant_folding=True)
    except Exception as exc:  # the exporters raise many types (torch.onnx.OnnxExporterError, RuntimeError, ...)
        raise CheckpointError(f"ONNX export failed ({'dynamo' if dynamo else 'torchscript'} exporter): "
                              f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}") from exc
    model = onnx.load(str(path))
    digest = weights_digest(net)
    written = next((o.version for o in model.opset_import if o.domain in ("", "ai.onnx")), opset)
    from ._version import __version__

    meta = {"depth": net.depth, "degree": tree_degree(net.depth), "use_sdf": use_sdf,
            "kappa_max": float(net.vehicle.kappa_max), "hypotheses": int(net.hypotheses),
            "vehicle": dataclasses.asdict(net.vehicle), "opset": int(written),
            "exporter": "torch.onnx dynamo" if dynamo else "torch.onnx torchscript",
            "window": [LOCAL_SIZE, LOCAL_RESOLUTION, LOCAL_REAR], "weights_sha256": digest.hexdigest(),
            "weights_source": str(weights_source), "version": __version__, "torch": torch.__version__}
    del model.metadata_props[:]
    for key, value in meta.items():
        entry = model.metadata_props.add()
        entry.key, entry.value = META_PREFIX + key, json.dumps(value)
    model.producer_name = "nnwarmstart"
    model.doc_string = "nnwarmstart planner network + B-spline tree construction (see nnwarmstart.onnx_backend)"
    try:
        onnx.checker.check_model(model)
    except onnx.checker.ValidationError as exc:
        raise CheckpointError(f"exported model does not pass onnx.checker: {exc}") from exc
    onnx.save(model, str(path))
    return path


def weights_digest(network: Any) -> "hashlib._Hash":
    """SHA-256 over a network's ``state_dict`` (names and bytes), as recorded in an export's metadata."""
    digest = hashlib.sha256()
    for key, value in network.state_dict().items():
        digest.update(key.encode())
        digest.update(value.detach().cpu().numpy().tobytes())
    return digest


def cache_directory() -> Path:
    """Where :func:`cached_export` keeps its models: ``$NNWARMSTART_CACHE`` or ``~/.cache/nnwarmstart``,
    subfolder ``onnx`` (as the optimizer's compiled functions keep theirs under ``casadi``)."""
    root = os.environ.get("NNWARMSTART_CACHE")
    return (Path(root) if root else Path.home() / ".cache" / "nnwarmstart") / "onnx"


def cached_export(network: Any, directory: str | Path | None = None) -> Path:
    """The ONNX export (:func:`export_onnx`, default opset and exporter) of ``network``, written once and
    found again by every later call, in this process or another.

    The file name is a digest of everything the graph depends on: the weights (:func:`weights_digest`), the
    architecture, the vehicle, the opset, the torch and nnwarmstart versions and the source of the modules
    that define the graph (network, tree construction, this exporter); so changed weights, changed code
    or an upgrade export anew and a stale file is never read. The file is written to a temporary name and
    renamed, so concurrent processes never read a half-written model. Raises what :func:`export_onnx`
    raises, and :class:`OSError` when the directory cannot be written.
    """
    import torch

    from ._version import __version__

    key = hashlib.sha256(weights_digest(network).digest())
    for module in ("network.py", "bspline.py", "onnx_backend.py"):
        key.update((Path(__file__).resolve().parent / module).read_bytes())
    key.update(json.dumps([dataclasses.asdict(network.config), dataclasses.asdict(network.vehicle), DEFAULT_OPSET,
                           torch.__version__, __version__], sort_keys=True).encode())
    folder = cache_directory() if directory is None else Path(directory)
    path = folder / f"planner_{key.hexdigest()[:24]}.onnx"
    if not path.is_file():
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(dir=folder) as tmp:
            os.replace(export_onnx(network, Path(tmp) / path.name, weights_source="nnwarmstart.onnx_backend.cached_export"),
                       path)
    return path


def _read_info(meta: Mapping[str, str], path: Path) -> OnnxModelInfo:
    try:
        values = {k[len(META_PREFIX):]: json.loads(v) for k, v in meta.items() if k.startswith(META_PREFIX)}
        kappa_max = float(values["kappa_max"])
        vehicle = Vehicle(**values["vehicle"]) if "vehicle" in values else Vehicle(kappa_max=kappa_max)
        info = OnnxModelInfo(int(values["depth"]), int(values["degree"]), bool(values["use_sdf"]),
                             kappa_max, int(values["opset"]), str(values["exporter"]),
                             tuple(values["window"]), str(values.get("weights_sha256", "")),
                             int(values.get("hypotheses", 1)), vehicle)
    except (KeyError, TypeError, ValueError) as exc:  # InputError (a bad stored vehicle) is a ValueError
        raise CheckpointError(f"{path} is not a model written by `nnws export` (metadata: {exc})") from exc
    if info.window != (LOCAL_SIZE, LOCAL_RESOLUTION, LOCAL_REAR):
        raise CheckpointError(f"{path} was exported for window {info.window}, this nnwarmstart uses "
                              f"{(LOCAL_SIZE, LOCAL_RESOLUTION, LOCAL_REAR)}")
    return info


class OnnxNetwork:
    """The exported planner under onnxruntime: the calls :class:`nnwarmstart.Planner` makes on a
    PlannerNet, without torch.

    ``threads``: onnxruntime intra-op threads (default 1: one scenario is too small to split, and on the
    shared 2-core machine one thread also gave the best batch throughput; ``None`` = onnxruntime's default,
    all cores). ``spin``: let idle pool threads spin (onnxruntime's default) instead of sleeping; off by
    default, like ``OMP_WAIT_POLICY=PASSIVE`` for torch, because spinning threads slow everything
    else on a loaded machine. ``benchmarks/bench_network.py`` times the settings.
    """

    def __init__(self, path: str | Path, threads: int | None = 1, spin: bool = False) -> None:
        import onnxruntime as ort

        self.path = Path(path)
        if not self.path.is_file():
            raise CheckpointError(f"ONNX model {self.path} does not exist")
        opts = ort.SessionOptions()
        if threads is not None:
            if not isinstance(threads, int) or isinstance(threads, bool) or threads < 1:
                raise InputError(f"threads must be a positive integer, got {threads!r}")
            opts.intra_op_num_threads = threads
            opts.inter_op_num_threads = 1
        opts.add_session_config_entry("session.intra_op.allow_spinning", "1" if spin else "0")
        try:
            self.session = ort.InferenceSession(str(self.path), sess_options=opts, providers=["CPUExecutionProvider"])
        except Exception as exc:  # onnxruntime raises its own exception types for unreadable models
            raise CheckpointError(f"{self.path} is not a loadable ONNX model: {type(exc).__name__}: "
                                  f"{str(exc).splitlines()[0] if str(exc) else ''}") from exc
        self.info = _read_info(self.session.get_modelmeta().custom_metadata_map, self.path)
        self.input_names = tuple(i.name for i in self.session.get_inputs())
        want = tuple(n for n in INPUTS if self.info.use_sdf or n != "sdf")
        if self.input_names != want:
            raise CheckpointError(f"{self.path} has inputs {self.input_names}, expected {want}")
        self.output_names = tuple(o.name for o in self.session.get_outputs())
        if self.output_names not in (OUTPUTS, OUTPUTS[:2]):
            raise CheckpointError(f"{self.path} has outputs {self.output_names}, expected {OUTPUTS}")

    # the attributes Planner reads on a PlannerNet
    @property
    def config(self) -> OnnxModelInfo:
        """The model's declared configuration (``use_sdf``, ``depth``, ...)."""
        return self.info

    @property
    def depth(self) -> int:
        return self.info.depth

    @property
    def hypotheses(self) -> int:
        """K, hypotheses per inference."""
        return self.info.hypotheses

    @property
    def vehicle(self) -> Vehicle:
        """The vehicle the exported network was trained for."""
        return self.info.vehicle

    def eval(self) -> "OnnxNetwork":
        """No-op (an exported graph is always in inference mode); mirrors ``torch.nn.Module.eval``."""
        return self

    def control_points(self, occupied: Any, goal: Any, kappa0: Any, sdf: Any = None) -> np.ndarray:
        """Control points (B, 2**D + 4, 2) float64 [m] of the best-scored hypothesis for numpy inputs
        ``occupied`` (B, 128, 128), ``goal`` (B, 3), ``kappa0`` (B,) and ``sdf`` (B, 128, 128) when the
        model uses it."""
        ctrl = self.session.run(["control_points"], self._feeds(occupied, goal, kappa0, sdf))[0].astype(np.float64)
        return self._exact_ends(ctrl, goal, kappa0)

    def hypothesis_control_points(self, occupied: Any, goal: Any, kappa0: Any,
                                  sdf: Any = None) -> tuple[np.ndarray, np.ndarray]:
        """All K hypotheses: control points (B, K, 2**D + 4, 2) float64 [m] and score logits (B, K)
        (zeros for a model exported before hypotheses existed), inputs as :meth:`control_points`."""
        feeds = self._feeds(occupied, goal, kappa0, sdf)
        if self.output_names == OUTPUTS[:2]:
            ctrl = self.session.run(["control_points"], feeds)[0].astype(np.float64)[:, None]
            return self._exact_ends(ctrl, goal, kappa0), np.zeros(ctrl.shape[:2])
        ctrl, logits = self.session.run(["hypotheses", "scores"], feeds)
        return self._exact_ends(ctrl.astype(np.float64), goal, kappa0), logits.astype(np.float64)

    def _exact_ends(self, ctrl: np.ndarray, goal: Any, kappa0: Any) -> np.ndarray:
        """``ctrl`` (B, [K,] N, 2) with the five fixed control points (start, start tangent and curvature,
        goal tangent, goal; :func:`~nnwarmstart.bspline.end_control_points`) recomputed in float64 from the
        caller's ``goal`` and ``kappa0``, as the torch network's float64 tree construction has them: every
        path then starts and ends exactly at its poses (the graph's float32 gives them to about 1e-6 m),
        the inner points keep the graph's float32 values."""
        n = ctrl.shape[-2]
        ends = end_control_points(np.asarray(goal, dtype=np.float64), np.asarray(kappa0, dtype=np.float64), n,
                                  self.info.degree)
        for index, point in zip((0, 1, 2, n - 2, n - 1), ends):
            ctrl[..., index, :] = point if ctrl.ndim == 3 else point[:, None]
        return ctrl

    def _feeds(self, occupied: Any, goal: Any, kappa0: Any, sdf: Any) -> dict[str, np.ndarray]:
        occ = np.asarray(occupied, dtype=np.float32)
        goal = np.asarray(goal, dtype=np.float32)
        kappa0 = np.asarray(kappa0, dtype=np.float32)
        if occ.ndim != 3 or occ.shape[1:] != (LOCAL_SIZE, LOCAL_SIZE):
            raise ShapeError(f"occupied must have shape (B, {LOCAL_SIZE}, {LOCAL_SIZE}), got {occ.shape}")
        b = occ.shape[0]
        if goal.shape != (b, 3) or kappa0.shape != (b,):
            raise ShapeError(f"goal must be ({b}, 3) and kappa0 ({b},), got {goal.shape} and {kappa0.shape}")
        feeds = {"occupied": occ, "goal": goal, "kappa0": kappa0}
        if self.info.use_sdf:
            if sdf is None:
                raise InputError("this model needs the sdf input")
            sdf = np.asarray(sdf, dtype=np.float32)
            if sdf.shape != occ.shape:
                raise ShapeError(f"sdf must have shape {occ.shape}, got {sdf.shape}")
            feeds["sdf"] = sdf
        for name, value in feeds.items():
            if not np.all(np.isfinite(value)):
                raise InputError(f"{name} contains NaN or infinity")
        return feeds

    def paths(self, batch: Mapping[str, Any]) -> list[BSplinePath]:
        """One :class:`BSplinePath` per scenario of a batch dict (``occupied``, ``goal``, ``kappa0``,
        ``sdf``: numpy arrays or CPU torch tensors), in the start frame; the best-scored hypothesis."""
        ctrl = self.control_points(*self._batch_inputs(batch))
        return [BSplinePath(c, self.info.degree) for c in ctrl]

    def hypotheses_of(self, batch: Mapping[str, Any]) -> list[list[tuple[BSplinePath, float]]]:
        """Per scenario of a batch dict (as :meth:`paths`), its K ``(path, score)`` pairs, best score first
        (score: sigmoid probability of feasibility; 0.5 for a K = 1 model), as
        :meth:`PlannerNet.hypotheses_of`."""
        ctrl, logits = self.hypothesis_control_points(*self._batch_inputs(batch))
        return [_ranked(c, s, self.info.degree) for c, s in zip(ctrl, logits)]

    def _batch_inputs(self, batch: Mapping[str, Any]) -> tuple[Any, ...]:
        for key in ("occupied", "goal", "kappa0") + (("sdf",) if self.info.use_sdf else ()):
            if key not in batch:
                raise InputError(f"batch lacks '{key}'")
        return (*(np.asarray(batch[k]) for k in ("occupied", "goal", "kappa0")),
                np.asarray(batch["sdf"]) if self.info.use_sdf else None)

    def plan_local(self, grid: OccupancyGrid, goal: Pose, kappa0: float = 0.0) -> BSplinePath:
        """Single inference for one local window, as :meth:`PlannerNet.plan_local`."""
        require_local_window(grid)
        if not isinstance(goal, Pose):
            raise InputError(f"goal must be a Pose, got {type(goal).__name__}")
        ctrl = self.control_points(grid.occupied[None], [[goal.x, goal.y, goal.theta]], [float(kappa0)],
                                   sdf=grid.sdf[None] if self.info.use_sdf else None)
        return BSplinePath(ctrl[0], self.info.degree)

    def plan_hypotheses(self, grid: OccupancyGrid, goal: Pose, kappa0: float = 0.0) -> list[tuple[BSplinePath, float]]:
        """All K hypotheses for one local window as ``(path, score)``, best score first, as
        :meth:`PlannerNet.plan_hypotheses`; the first path is :meth:`plan_local`'s."""
        require_local_window(grid)
        if not isinstance(goal, Pose):
            raise InputError(f"goal must be a Pose, got {type(goal).__name__}")
        ctrl, logits = self.hypothesis_control_points(grid.occupied[None], [[goal.x, goal.y, goal.theta]], [float(kappa0)],
                                                      sdf=grid.sdf[None] if self.info.use_sdf else None)
        return _ranked(ctrl[0], logits[0], self.info.degree)


def _ranked(ctrl: np.ndarray, logits: np.ndarray, degree: int) -> list[tuple[BSplinePath, float]]:
    """``(path, sigmoid(logit))`` pairs best logit first, ties lower index first (the graph's argmax)."""
    order = np.argsort(-logits, kind="stable")
    prob = 1.0 / (1.0 + np.exp(-logits))
    return [(BSplinePath(ctrl[k], degree), float(prob[k])) for k in order]
