"""Would the geometric (seed 003) corner-state reading help where the learned classifier is unsure?
On the classifier's validation configurations of a training-towel dataset (the same split as
train.py model=corner_state: statetrain.val_configurations), with the own edge model's edges, it
counts for each confidence cut how often the learned and the geometric readings are right on the
lateral points below it, and the accuracy of reading those geometrically.

    python scripts/state_fallback.py data/paper_train_s0 --every 2
"""
from __future__ import annotations

import argparse

import numpy as np

import unfolding  # noqa: F401  (import-order guard)
from clothsim.dataset import Dataset
from unfolding.statenet import CornerStateModel
from unfolding.statetrain import val_configurations
from unfolding.views import ViewReader


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("dataset", help="a training-towel dataset (the classifier's own)")
    ap.add_argument("--own", default="outputs/runs/edge_unet_scale/model.onnx")
    ap.add_argument("--state-model", default="outputs/runs/corner_state/model.onnx")
    ap.add_argument("--seed", type=int, default=0, help="the classifier's training seed (its split)")
    ap.add_argument("--val-fraction", type=float, default=0.2)
    ap.add_argument("--every", type=int, default=1, help="use every n-th view")
    ap.add_argument("--cuts", type=float, nargs="+", default=[0.5, 0.6, 0.7, 0.8])
    a = ap.parse_args()
    views = ViewReader(own=a.own)
    sm = CornerStateModel(a.state_model)
    ds = Dataset(a.dataset)
    val = sorted(np.asarray(val_configurations(np.arange(len(ds)), a.seed, a.val_fraction)).tolist())
    y, P, g = [], [], []
    for i in val:
        c = ds.configuration(i)
        for v in range(0, c["depth"].shape[0], a.every):
            view = views.read(c, v)
            an, pr = view.analysis, sm.probabilities(*view)
            for s in ("left", "right"):
                if s in pr:
                    y.append(int(c[f"{s}_state"][v]))
                    P.append(np.asarray(pr[s]))
                    g.append(an[s].state)
    y, P, g = np.array(y), np.stack(P), np.array(g)
    lp, conf = P.argmax(1), P.max(1)
    print(f"{a.dataset}: validation configurations {val}, {len(y)} lateral points; "
          f"learned {100 * (lp == y).mean():.1f} %, geometric {100 * (g == y).mean():.1f} %")
    for t in a.cuts:
        low = conf < t
        mix = np.where(low, g, lp)
        print(f"  top probability < {t}: {int(low.sum())} points, learned right {int((lp[low] == y[low]).sum())}, "
              f"geometric right {int((g[low] == y[low]).sum())}; geometric below the cut: {100 * (mix == y).mean():.1f} %")


if __name__ == "__main__":
    main()
