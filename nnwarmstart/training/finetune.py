"""Fine-tuning: a network's weights started from a checkpoint, also one with fewer hypotheses or a
narrower head (a larger ``hidden``: the stored network widened so that it computes the same paths)."""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path
from typing import Any

import torch

from ..bspline import n_outputs
from ..checkpoint_format import load_checkpoint
from ..errors import CheckpointError
from ..network import PlannerNet, model_from_checkpoint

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
    A stored network with a smaller ``hidden`` (the map summary and the head's layers) is first widened by
    :func:`widen_hidden`, which keeps its paths and scores exactly, so that the extra capacity starts from
    the stored network rather than from scratch. Anything else raises :class:`CheckpointError`. The
    returned network plans for the checkpoint's vehicle."""
    data = load_checkpoint(path)
    source = model_from_checkpoint(data, path)
    if source.config.hidden < model.config.hidden:
        source = widen_hidden(source, model.config.hidden, seed)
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


def widen_hidden(source: PlannerNet, hidden: int, seed: int = 0) -> PlannerNet:
    """``source`` with ``hidden`` units in its map summary and head (``hidden // 2`` in the head's second
    layer) instead of its own, computing the same outputs: the stored units keep their weights, the new
    units get a fresh seeded initialisation on their inputs and zero weights on their outputs (so they add
    nothing until training moves those), and the stored units read nothing from the new ones. Function
    preserving widening (Net2Net's idea, Chen et al. 2016, with zero instead of split outgoing weights)."""
    h, big = source.config.hidden, int(hidden)
    if big < h or big % 2 or h % 2:
        raise CheckpointError(f"cannot widen a network of hidden {h} to {hidden}: it needs an even size >= {h}")
    cfg = {**asdict(source.config), "hidden": big}
    with torch.random.fork_rng(devices=[]):  # the caller's random stream is left as it was
        torch.manual_seed(int(seed) * 104_729 + 3)
        wide = PlannerNet.from_config(cfg, vehicle=source.vehicle)
    src = {k: v.detach() for k, v in source.state_dict().items()}
    out = {k: v.detach().clone() for k, v in wide.state_dict().items()}
    last = len(source.head) - 1
    for name, value in src.items():
        if name.startswith(("map_encoder.", "pose_encoder.")) and name != "map_encoder.9.weight" \
                and name != "map_encoder.9.bias":
            out[name] = value.clone()
    half = h // 2
    out["map_encoder.9.weight"][:h] = src["map_encoder.9.weight"]
    out["map_encoder.9.bias"][:h] = src["map_encoder.9.bias"]
    w0 = out["head.0.weight"]  # inputs: the map summary (big), then the pose features (64)
    w0[:h] = 0.0
    w0[:h, :h] = src["head.0.weight"][:, :h]
    w0[:h, big:] = src["head.0.weight"][:, h:]
    out["head.0.bias"][:h] = src["head.0.bias"]
    w2 = out["head.2.weight"]
    w2[:half] = 0.0
    w2[:half, :h] = src["head.2.weight"]
    out["head.2.bias"][:half] = src["head.2.bias"]
    for name in (f"head.{last}", "score_head"):
        if f"{name}.weight" in src:
            w = out[f"{name}.weight"]
            w.zero_()
            w[:, :half] = src[f"{name}.weight"]
            out[f"{name}.bias"] = src[f"{name}.bias"].clone()
    wide.load_state_dict(out, strict=True)
    return wide.eval()


def frozen_entries(model: PlannerNet, source: PlannerNet) -> dict[str, torch.Tensor]:
    """Per parameter name of ``model``, a bool mask (the parameter's shape) of the entries that hold
    ``source``'s own network after :func:`init_from_checkpoint` (``source``: the stored network, of smaller
    or equal ``hidden`` and a K that divides ``model``'s): every convolution and the pose encoder, the
    first ``source.hidden`` units of the map summary and of the head's first layer (with all their
    inputs, including the zero weights from the new units), the first ``hidden // 2`` of its second, the
    stored hypotheses' rows of the last layer and of the score head. Held fixed, they keep the stored
    network's hypotheses (the first K of ``model``'s) and their scores as they were, to float rounding,
    while the new units and hypotheses learn (``training.freeze_init``)."""
    mine, theirs = asdict(model.config), asdict(source.config)
    diff = [k for k in mine if k not in ("hidden", "hypotheses") and mine[k] != theirs[k]]
    if diff or source.config.hidden > model.config.hidden or model.hypotheses % source.hypotheses:
        raise CheckpointError(f"cannot hold a network of {theirs} fixed inside one of {mine}: it must differ only by "
                              "a smaller or equal hidden and a K that divides the trained one's")
    h, half = source.config.hidden, source.config.hidden // 2
    rows = source.hypotheses * n_outputs(model.depth)
    last = f"head.{len(model.head) - 1}."
    leading = {"map_encoder.9.": h, "head.0.": h, "head.2.": half, last: rows, "score_head.": source.hypotheses}
    masks = {}
    for name, param in model.named_parameters():
        mask = torch.zeros_like(param, dtype=torch.bool)
        if name.startswith(("map_encoder.", "pose_encoder.")) and not name.startswith("map_encoder.9."):
            mask[...] = True
        else:
            for prefix, n in leading.items():
                if name.startswith(prefix) and not (prefix == "score_head." and source.score_head is None):
                    mask[:n] = True
        masks[name] = mask
    return masks


def freeze_entries(model: PlannerNet, masks: dict[str, torch.Tensor]) -> list[Any]:
    """Gradient hooks that zero the gradient of the ``masks`` entries of ``model``'s parameters, so that
    Adam (whose step is zero where every gradient so far was zero) never moves them; returns the hook
    handles."""
    handles = []
    for name, param in model.named_parameters():
        mask = masks[name].to(param.device)
        if bool(mask.any()):
            handles.append(param.register_hook(lambda grad, m=mask: grad.masked_fill(m, 0.0)))
    return handles
