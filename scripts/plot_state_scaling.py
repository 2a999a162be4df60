"""Corner-state accuracy against the number of training configurations, from one
scripts/lateral_accuracy.py output that scores several --state-model side by side (model0, model1, ...).

    python scripts/lateral_accuracy.py data/heldout_train_s2 --own models/own.onnx \
        --state-model A.onnx --state-model B.onnx --state-model C.onnx > heldout.txt
    python scripts/plot_state_scaling.py heldout.txt --configurations 40 120 160 --out docs/state_scaling.png

The error bars are the paired configuration-bootstrap intervals of each model's difference from
model0, drawn about its accuracy (model0 has none): views of one configuration are one shape.
"""
from __future__ import annotations

import argparse
import re
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

LINE = re.compile(r"^\s*(model\d+)_(\w+?):\s+([\d.]+) % of (\d+) lateral points")
PAIR = re.compile(r"^(model\d+)_(\w+) - model0_\w+: ([+-][\d.]+) points, .* \[([+-][\d.]+), ([+-][\d.]+)\]")


def parse(text: str, edges: str):
    """({model: accuracy %}, {model: (lo, hi) of the difference from model0}, points) for one edge set."""
    acc, ci, n = {}, {}, None
    for ln in text.splitlines():
        m = LINE.match(ln)
        if m and m.group(2) == edges:
            acc[m.group(1)], n = float(m.group(3)), int(m.group(4))
        p = PAIR.match(ln)
        if p and p.group(2) == edges:
            ci[p.group(1)] = (float(p.group(4)), float(p.group(5)))
    return acc, ci, n


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scores", help="a lateral_accuracy.py output with model0, model1, ...")
    ap.add_argument("--configurations", type=int, nargs="+", required=True,
                    help="training configurations of model0, model1, ... in order")
    ap.add_argument("--edges", default="own", help="which edge set's rows: own or oracle")
    ap.add_argument("--out", required=True)
    a = ap.parse_args(argv)
    acc, ci, n = parse(open(a.scores).read(), a.edges)
    models = sorted(acc, key=lambda k: int(k[5:]))
    if len(models) != len(a.configurations):
        ap.error(f"--configurations has {len(a.configurations)} values but {a.scores} scores {len(models)} "
                 f"models with {a.edges} edges ({models})")
    missing = [m for m in models[1:] if m not in ci]
    if missing:
        ap.error(f"{a.scores} has no interval for {missing} with {a.edges} edges: run lateral_accuracy.py with "
                 f"--bootstrap above 0")
    y = [acc[m] for m in models]
    lo = [0.0 if m == "model0" else acc[m] - (acc["model0"] + ci[m][0]) for m in models]
    hi = [0.0 if m == "model0" else (acc["model0"] + ci[m][1]) - acc[m] for m in models]
    fig, ax = plt.subplots(figsize=(6, 3.8))
    ax.errorbar(a.configurations, y, yerr=[lo, hi], marker="o", capsize=4)
    for x, v in zip(a.configurations, y):
        ax.annotate(f"{v:.1f} %", (x, v), textcoords="offset points", xytext=(6, -12))
    ax.set_xlabel("training-towel configurations trained on")
    ax.set_ylabel("held-out points correct (%)")
    ax.set_title(f"Corner-state classifier, {n} held-out lateral points, {a.edges} edges\n"
                 f"bars: 95 % interval of the difference from the first model (configurations resampled)",
                 fontsize=9)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(a.out, dpi=120)
    print(f"wrote {a.out}: " + ", ".join(f"{c} configurations {v:.1f} %" for c, v in zip(a.configurations, y)))


if __name__ == "__main__":
    sys.exit(main())
