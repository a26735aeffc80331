"""``nnws export``: write the planner network, tree construction included, as an ONNX model."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "export", help="export the network (with the B-spline tree construction) to ONNX",
        description="Write the planner network and its tree construction as one ONNX graph: inputs occupied "
                    "(B,128,128), [sdf (B,128,128) if the network uses it], goal (B,3), kappa0 (B,); outputs "
                    "control_points (B,N,2) and phi; dynamic batch; the opset and the network config are stored "
                    "in the model metadata. Plan with it via Planner(backend='onnxruntime', model=FILE). "
                    "Checks the export against torch on test scenarios before it returns.")
    p.add_argument("--onnx", required=True, type=Path, help="ONNX file to write (its folder is created)")
    p.add_argument("--weights", type=Path, default=None,
                   help="network checkpoint written by `nnws train` (default: the bundled weights)")
    p.add_argument("--opset", type=int, default=None, help="ONNX opset (default 17)")
    p.add_argument("--dynamo", action="store_true",
                   help="use torch's torch.export-based exporter instead of the TorchScript tracer (default)")
    p.add_argument("--verify", type=int, default=16,
                   help="test scenarios to compare onnxruntime with torch on after writing (default 16, 0 = skip)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from ..errors import CheckpointError, InputError
    from ..onnx_backend import DEFAULT_OPSET, OnnxNetwork, export_onnx

    if args.verify < 0:
        raise InputError("--verify must be >= 0")
    if args.weights is not None:
        from ..checkpoint import load_model

        net, source = load_model(args.weights), str(args.weights)
    else:
        from ..network import PlannerNet

        net, source = PlannerNet.default(), "bundled"
    path = export_onnx(net, args.onnx, DEFAULT_OPSET if args.opset is None else args.opset, dynamo=args.dynamo,
                       weights_source=source)
    onnx_net = OnnxNetwork(path)
    print(f"wrote {path} (opset {onnx_net.info.opset}, {onnx_net.info.exporter}, weights: {source})")
    if args.verify:
        from ..scenarios import SPLITS, generate

        worst = 0.0
        for s in generate(args.verify, SPLITS["test"][0]):
            local = s.grid.local(s.start)
            goal = s.goal.relative_to(s.start)
            a = net.plan_local(local, goal, s.start.kappa).control_points
            b = onnx_net.plan_local(local, goal, s.start.kappa).control_points
            worst = max(worst, float(np.abs(a - b).max()))
        print(f"onnxruntime vs torch on {args.verify} test scenarios: max control point difference {worst:.2e} m")
        if worst > 1e-4:
            raise CheckpointError(f"the exported model differs from torch by {worst:.2e} m (> 1e-4 m)")
    return 0
