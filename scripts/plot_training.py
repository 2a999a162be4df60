"""Seed 003 Fig. 12 (top): training and validation loss / accuracy per epoch, from the CSV logs
that train.py writes. python scripts/plot_training.py outputs/runs/local_patch ... --out docs/x.png"""
from __future__ import annotations

import argparse
import csv
from collections import defaultdict
from pathlib import Path

import numpy as np


def epochs(run: Path) -> dict:
    f = run / "csv" / "metrics.csv"
    if not f.is_file():
        raise FileNotFoundError(f"{f} not found: is {run} a train.py run directory?")
    per = defaultdict(lambda: defaultdict(list))
    with open(f) as fh:
        for row in csv.DictReader(fh):
            e = int(row["epoch"]) if row.get("epoch") else None
            if e is None:
                continue
            for k, v in row.items():
                if k not in ("epoch", "step") and v not in ("", None):
                    per[k][e].append(float(v))
    return {k: (np.array(sorted(d)), np.array([np.mean(d[e]) for e in sorted(d)])) for k, d in per.items()}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("runs", nargs="+")
    ap.add_argument("--out", default="docs/training_curves.png")
    a = ap.parse_args()
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(a.runs), 2, figsize=(8, 2.6 * len(a.runs)), dpi=110, squeeze=False)
    for row, run in zip(axes, a.runs):
        m = epochs(Path(run))
        name = Path(run).name
        for ax, key in zip(row, ("loss", "acc")):
            for split, style in (("train", "-"), ("val", "--")):
                k = f"{split}/{key}"
                if k in m:
                    ax.plot(m[k][0] + 1, (100 if key == "acc" else 1) * m[k][1], style, marker="o", ms=3, label=split)
            ax.set_title(f"{name}: {'loss' if key == 'loss' else 'edge-pixel accuracy (%)'}", fontsize=9)
            ax.set_xlabel("epoch")
            ax.legend(fontsize=7)
            ax.grid(alpha=0.3)
    fig.tight_layout()
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(a.out)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
