"""The training log: ``history.csv`` and the learning-curve picture, rewritten after every epoch."""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any, Iterable, Mapping

HISTORY_FIELDS = ["epoch", "step", "train_loss", "val_loss", "val_accuracy", "val_accuracy_any", "val_accuracy_sdf",
                  "val_mean_max_kappa", "val_curv", "val_coll", "val_sdf", "val_score_loss", "epoch_seconds",
                  "elapsed_seconds", "samples_per_s"]


def write_history(rows: Iterable[Mapping[str, Any]], out_dir: Path) -> None:
    """Rewrite ``history.csv`` and ``learning_curve.png`` from all rows so far."""
    rows = list(rows)
    with open(out_dir / "history.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, HISTORY_FIELDS)
        writer.writeheader()
        writer.writerows({k: r.get(k) for k in HISTORY_FIELDS} for r in rows)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ep = [r["epoch"] for r in rows]
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4))
    ax1.plot(ep, [r["train_loss"] for r in rows], "o-", label="train")
    ax1.plot(ep, [r["val_loss"] for r in rows], "s-", label="validation")
    ax1.set_yscale("log")
    ax1.set_xlabel("epoch")
    ax1.set_ylabel("mean loss")
    ax1.legend()
    ax2.plot(ep, [100 * r["val_accuracy"] for r in rows], "o-", label="judge (docs/design.md §7)")
    if any(r.get("val_accuracy_any") not in (None, r["val_accuracy"]) for r in rows):
        ax2.plot(ep, [100 * (r.get("val_accuracy_any") or math.nan) for r in rows], "^-", label="judge, any hypothesis")
    ax2.plot(ep, [100 * r["val_accuracy_sdf"] for r in rows], "--", label="SDF proxy")
    ax2.set_xlabel("epoch")
    ax2.set_ylabel("validation accuracy [%]")
    ax2.set_ylim(0, 100)
    ax2.grid(alpha=0.3)
    ax2.legend()
    fig.tight_layout()
    fig.savefig(out_dir / "learning_curve.png", dpi=110)
    plt.close(fig)
