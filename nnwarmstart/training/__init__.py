"""Training of :class:`PlannerNet` with the paper's loss: config, in-memory data, loop, logs, checkpoints.

The loop is deliberately plain: Adam (paper: lr 5e-4, batch 128), one seeded permutation per epoch, a
checkpoint ``last.pt`` every ``checkpoint_every`` steps and at every epoch end (so a killed run loses
little and ``resume`` continues exactly where it stopped), ``best.pt`` by validation accuracy, ``final.pt``
(the last epoch's weights, no optimizer state) when every epoch has run, a CSV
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

Hypotheses: a network with ``network.hypotheses = K > 1`` is trained with
:func:`nnwarmstart.losses.hypothesis_loss` (winner-takes-all + score cross entropy, one forward pass for
all K); validation then reports the exact judge's accuracy on the best-scored hypothesis
(``val_accuracy``, which picks ``best.pt``) and on any of the K (``val_accuracy_any``). Fine-tuning:
``training.init_from`` names a checkpoint (read with ``weights_only``) whose weights start the run, see
:func:`init_from_checkpoint`; ``--resume`` continues from ``last.pt`` and ignores it.

The package reads bottom-up: ``config`` (the settings), ``data`` (scenarios in memory), ``validation``,
``finetune`` (weights from a checkpoint), ``history`` (logs) and ``loop`` (:func:`train`).
"""

from __future__ import annotations

from .config import DataConfig, OptimConfig, TrainConfig
from .data import SDF_STEP, PackedScenarios, load_split
from .finetune import INIT_SCORE_LEAD, init_from_checkpoint
from .history import HISTORY_FIELDS, write_history
from .loop import TrainResult, train
from .validation import Evaluation, Judge, evaluate_model, sdf_judge

__all__ = ["DataConfig", "Evaluation", "HISTORY_FIELDS", "INIT_SCORE_LEAD", "Judge", "OptimConfig", "PackedScenarios",
           "SDF_STEP", "TrainConfig", "TrainResult", "evaluate_model", "init_from_checkpoint", "load_split", "sdf_judge",
           "train", "write_history"]
