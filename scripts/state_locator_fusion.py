"""Does the corner locator's presence head sharpen the corner-state classifier's reading?

Both read the same window around a lateral point. The locator's P(present) is trained to say
whether a free corner (adjacent to the held one) is visible in the window: true for a real corner
and for a corner folded forward in view, mostly false when the corner is folded backward or
hidden under a forward flap. This script collects, per lateral point of dataset frames, the
ground-truth state, the classifier's 5 probabilities and the locator's P(present) (own edges or
the mesh's exact ones), and scores the planner's reading (policy.read_state) with and without the
fusion of fuse_presence (below) for a grid of weights. Choose on the training towel's validation
configurations (--validation) only; the test cloths are reported, never chosen by.

    python scripts/state_locator_fusion.py data/paper_train_s0 --validation --cache /tmp/fuse_train.npz
    python scripts/state_locator_fusion.py data/test_{a,b,c,d}_s1000
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

import unfolding  # noqa: F401  (import before clothsim)
from clothsim.dataset import Dataset
from clothsim.states import STATE_NAMES, UNKNOWN


def fuse_presence(p, present: float, weight: float) -> np.ndarray:
    """The corner-state probabilities p reweighted by the corner locator's P(a free corner in the
    window): the states whose corner shows (real corner, forward visible) by present ** weight,
    those whose corner is hidden (backward, forward hidden) by (1 - present) ** weight, unknown
    not at all; renormalised. weight 0 returns p. Two nets trained on the same windows for two
    questions: where they disagree, the product says which reading both find less unlikely."""
    from clothsim.states import BACKWARD, FORWARD_HIDDEN, FORWARD_VISIBLE, REAL_CORNER

    p = np.asarray(p, float)
    w = float(weight)
    if w < 0:
        raise ValueError(f"--weights must be >= 0, got {weight!r}")
    if w == 0:
        return p
    q = float(np.clip(present, 1e-3, 1 - 1e-3))
    f = np.ones_like(p)
    f[[REAL_CORNER, FORWARD_VISIBLE]] = q ** w
    f[[BACKWARD, FORWARD_HIDDEN]] = (1 - q) ** w
    out = p * f
    return out / out.sum()



def collect(root, views, sm, loc, validation: bool, edges: str):
    from tqdm import tqdm
    from unfolding.statetrain import val_configurations

    ds = Dataset(root)
    idx = range(len(ds))
    if validation:
        keep = set(val_configurations(np.arange(len(ds)), 0, 0.2).tolist())
        idx = [i for i in idx if i in keep]
    T, P, Q = [], [], []
    for i in tqdm(idx, desc=Path(root).name):
        c = ds.configuration(i)
        for v in range(c["depth"].shape[0]):
            view = views.read(c, v, edges)
            pr, lo = sm.probabilities(*view), loc.locations(*view)
            for s in ("left", "right"):
                if s not in pr:
                    continue
                T.append(int(c[f"{s}_state"][v]))
                P.append(np.asarray(pr[s], float))
                Q.append(float(lo[s][1]))
    return np.asarray(T), np.stack(P), np.asarray(Q)


def score(T, P, Q, weight, min_p):
    from unfolding.policy import read_state

    pred = np.array([read_state(fuse_presence(p, q, weight), min_p)[0] for p, q in zip(P, Q)])
    judged = T != UNKNOWN
    return float((pred[judged] == T[judged]).mean()), pred


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("datasets", nargs="+")
    ap.add_argument("--validation", action="store_true", help="only the corner-state recipe's validation configurations")
    ap.add_argument("--edges", choices=("own", "exact"), default="own")
    ap.add_argument("--weights", default="0,0.25,0.5,1,2,4")
    ap.add_argument("--cache", default=None, help="npz to keep the collected points in (reused when present)")
    ap.add_argument("overrides", nargs="*", default=["models=release"], help="evaluate config overrides")
    a = ap.parse_args()
    from unfolding.statenet import CornerLocatorModel, CornerStateModel
    from unfolding.views import ViewReader

    views = ViewReader(overrides=a.overrides)
    cfg = views.cfg
    views.load_own(cfg["models"]["own"])
    min_p = cfg["policy"]["follow"].get("min_p")
    sm, loc = CornerStateModel(cfg["models"]["corner_state"]), CornerLocatorModel(cfg["models"]["corner_locator"])
    weights = [float(w) for w in a.weights.split(",")]
    for root in a.datasets:
        cache = Path(a.cache.replace("{name}", Path(root).name)) if a.cache else None
        if cache is not None and cache.exists():
            z = np.load(cache)
            T, P, Q = z["T"], z["P"], z["Q"]
        else:
            T, P, Q = collect(root, views, sm, loc, a.validation, a.edges)
            if cache is not None:
                np.savez(cache, T=T, P=P, Q=Q)
        n = int((T != UNKNOWN).sum())
        print(f"\n== {root} ({'validation, ' if a.validation else ''}{a.edges} edges): {n} judged lateral points")
        for w in weights:
            acc, pred = score(T, P, Q, w, min_p)
            m = np.zeros((5, 5), int)
            np.add.at(m, (T, pred), 1)
            print(f"  weight {w:4g}: {100 * acc:5.1f} %   confusion (rows true, cols predicted "
                  f"{[s[:8] for s in STATE_NAMES]}): {m[:4].tolist()}")


if __name__ == "__main__":
    sys.exit(main())
