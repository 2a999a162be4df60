"""Per-lateral-point corner-state accuracy of the planner's analysis on dataset frames.

Each frame's left and right points are judged by unfolding.corners.analyse (and, with --state-model,
by the learned corner-state classifier) from (a) the exact mesh edge labels (oracle) and (b) the
own edge model's ONNX probabilities, and compared with the frame's ground-truth states.

    python scripts/lateral_accuracy.py data/test_b_s1000 [--own outputs/runs/edge_unet_scale/model.onnx]
    python scripts/lateral_accuracy.py data/test_b_s1000 --own none   # mesh edges only, no edge model

With --hidden-min-p P the learned readings also go through the planner's rule (policy.read_state:
a forward-hidden reading below P whose runner-up is folded backward is read as backward), scored
as "<model>_<edges>_minp" beside the plain argmax. --validation keeps only the corner-state
recipe's validation configurations (unfolding.statetrain.val_configurations, seed 0, 0.2), the
frames on which the training towel's choices are made.

With two or more --state-model, each later model is compared with the first, configuration by
configuration: the views of one configuration show one hanging shape, so the lateral points are
not independent, and the difference's 95 % interval comes from resampling whole configurations
(--bootstrap resamples, seeded).

--arm NAME MODEL [MODEL ...] (repeatable) groups state models, e.g. one recipe trained with several
seeds: an arm's accuracy pools its members' lateral points (the mean over seeds), and each later arm
is compared with the first the same way, so a recipe is judged on more than one training run.
"""
from __future__ import annotations

import argparse
import sys

import numpy as np

import unfolding  # noqa: F401  (import before clothsim)
from clothsim.dataset import Dataset
from clothsim.states import STATE_NAMES
from edgenet.evaluation import accuracy_difference


def count(M, hits, key: str, config: int, true: int, pred: int):
    M[key][true, pred] += 1
    h = hits[key].setdefault(config, [0, 0])
    h[0] += int(true == pred)
    h[1] += 1


def paired_difference(ref: dict, other: dict, n: int, seed: int = 0):
    """(difference, 2.5 %, 97.5 %, configurations) in accuracy points of other - ref, from
    {configuration: [correct, total]}, resampling whole configurations."""
    cfgs = sorted(ref)
    a = np.array([ref[c] for c in cfgs], float)
    b = np.array([other[c] for c in cfgs], float)
    diff = lambda k: 100 * (b[k, 0].sum() - a[k, 0].sum()) / a[k, 1].sum()
    rng = np.random.default_rng(seed)
    boot = [diff(rng.integers(0, len(cfgs), len(cfgs))) for _ in range(int(n))]
    return diff(np.arange(len(cfgs))), *np.percentile(boot, [2.5, 97.5]), len(cfgs)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("datasets", nargs="+")
    ap.add_argument("--own", default="outputs/runs/edge_unet_scale/model.onnx",
                    help="the own edge model's ONNX, or 'none' to score the oracle (mesh) edges only")
    ap.add_argument("--state-model", action="append", default=[],
                    help="corner-state ONNX (train.py model=corner_state); repeat to score several side by side")
    ap.add_argument("--arm", nargs="+", action="append", default=[], metavar=("NAME", "MODEL"),
                    help="a named group of corner-state ONNX (e.g. one recipe's seeds); its members join "
                         "--state-model; repeat for each arm, the first is the reference")
    ap.add_argument("--tta-relief", type=float, nargs="+", default=None,
                    help="also score each --state-model with test-time augmentation (policy.state_tta): these relief factors")
    ap.add_argument("--tta-shift", type=int, default=0, help="with --tta-relief: policy.state_tta.shift_px")
    ap.add_argument("--pool", action="store_true",
                    help="with several datasets and --state-model: also each later model's difference from the first "
                         "over all datasets' lateral points together (resampling whole configurations of every set)")
    ap.add_argument("--every", type=int, default=1, help="use every n-th view")
    ap.add_argument("--configs", type=str, default=None, help="a:b slice of configurations")
    ap.add_argument("--hidden-min-p", type=float, default=None,
                    help="also score the learned readings through policy.read_state with this follow.min_p")
    ap.add_argument("--bootstrap", type=int, default=2000,
                    help="configuration resamples for the paired comparison of the state models (0 = off)")
    ap.add_argument("--validation", action="store_true",
                    help="only the corner-state recipe's validation configurations (seed 0, val_fraction 0.2)")
    a = ap.parse_args()
    for arm in a.arm:
        if len(arm) < 2:
            ap.error(f"--arm {' '.join(arm)}: expected a name and at least one model")
        a.state_model += [m for m in arm[1:] if m not in a.state_model]
    from unfolding.policy import read_state
    from unfolding.statetrain import val_configurations
    from unfolding.statenet import CornerStateModel
    from unfolding.views import ViewReader

    views = ViewReader(own=None if a.own == "none" else a.own)
    tta = None if a.tta_relief is None else {"relief": a.tta_relief, "shift_px": a.tta_shift}
    specs = [(p, None) for p in a.state_model] + ([(p, tta) for p in a.state_model] if tta else [])
    sms = {("model" if len(specs) == 1 else f"model{j}"): CornerStateModel(p, tta=t)
           for j, (p, t) in enumerate(specs)}
    for k, (p, t) in zip(sms, specs):
        print(f"{k} = {p}" + (f" (tta {t})" if t else ""))
    arms = {arm[0]: [next(k for k, (p, t) in zip(sms, specs) if p == m and t is None) for m in arm[1:]]
            for arm in a.arm}
    for name, keys in arms.items():
        print(f"arm {name} = {', '.join(keys)}")
    pooled = {}        # key -> {(dataset, configuration): [correct, total]} over every dataset (--pool)
    for root in a.datasets:
        ds = Dataset(root)
        minp = ("", "_minp") if a.hidden_min_p is not None else ("",)
        M = {k: np.zeros((5, 5), int) for k in ("oracle", "own", *(f"{m}_{e}{r}" for m in sms for e in ("oracle", "own")
                                                                    for r in minp))}
        idx = range(len(ds))
        if a.configs:
            s0, s1 = (int(x) if x else None for x in a.configs.split(":"))
            idx = list(idx)[s0:s1]
        if a.validation:
            idx = [i for i in idx if i in set(val_configurations(np.arange(len(ds)), 0, 0.2).tolist())]
        hits = {k: {} for k in M}      # key -> {configuration: [correct, total]}
        for i in idx:
            c = ds.configuration(i)
            for v in range(0, c["depth"].shape[0], a.every):
                gt = {"left": int(c["left_state"][v]), "right": int(c["right_state"][v])}
                # the mesh's exact edges ("oracle") and, with --own, the own model's
                for name, source in [("oracle", "exact")] + ([("own", "own")] if views.perc is not None else []):
                    view = views.read(c, v, source)
                    for s in ("left", "right"):
                        count(M, hits, name, i, gt[s], view.analysis[s].state)
                    for mk, sm in sms.items():
                        pr = sm.probabilities(*view)
                        for s in ("left", "right"):
                            count(M, hits, f"{mk}_{name}", i, gt[s], int(np.argmax(pr[s])) if s in pr else 4)
                            if a.hidden_min_p is not None:
                                count(M, hits, f"{mk}_{name}_minp", i, gt[s],
                                      read_state(pr[s], a.hidden_min_p)[0] if s in pr else 4)
        print(f"\n== {root}")
        for k, m in M.items():
            if m.sum() == 0:
                continue
            print(f"{k:>14}: {100 * np.trace(m) / m.sum():5.1f} % of {m.sum()} lateral points; "
                  f"rows true, cols predicted {[s[:8] for s in STATE_NAMES]}")
            for row in m:
                print("               ", row.tolist())
        for k, h in hits.items():
            pooled.setdefault(k, {}).update({(root, c): v for c, v in h.items()})
        print_differences(sms, hits, a.bootstrap)
        print_arms(arms, hits, a.bootstrap)
    if a.pool and len(a.datasets) > 1:
        print(f"\n== pooled over {len(a.datasets)} datasets")
        for k, h in pooled.items():
            if h:
                n = sum(v[1] for v in h.values())
                print(f"{k:>14}: {100 * sum(v[0] for v in h.values()) / n:5.1f} % of {n} lateral points")
        print_differences(sms, pooled, a.bootstrap)
        print_arms(arms, pooled, a.bootstrap)


def arm_hits(hits: dict, keys) -> dict:
    """{configuration: [correct, total]} summed over the arm's members' hits."""
    out: dict = {}
    for k in keys:
        for c, (ok, n) in hits[k].items():
            v = out.setdefault(c, [0, 0])
            v[0] += ok
            v[1] += n
    return out


# As paired_difference, for counts whose totals may differ (arms of unequal size): the difference of the
# two accuracies, resampling whole configurations
rate_difference = accuracy_difference


def print_arms(arms: dict, hits: dict, bootstrap: int):
    """Each arm's accuracy per edge set, and each later arm's difference from the first."""
    if not arms:
        return
    edge_sets = sorted({k.split("_", 1)[1] for k in hits if k.startswith("model") and "_" in k and hits[k]})
    first = next(iter(arms))
    for e in edge_sets:
        pooled = {name: arm_hits(hits, [f"{k}_{e}" for k in keys]) for name, keys in arms.items()}
        for name, h in pooled.items():
            n = sum(v[1] for v in h.values())
            print(f"arm {name} ({e}): {100 * sum(v[0] for v in h.values()) / n:5.1f} % of {n} lateral-point readings "
                  f"({len(arms[name])} models)")
        for name, h in pooled.items():
            if name != first and bootstrap > 0:
                d, lo, hi, n = rate_difference(pooled[first], h, bootstrap)
                print(f"arm {name} - arm {first} ({e}): {d:+.1f} points, 95 % interval over {n} resampled "
                      f"configurations [{lo:+.1f}, {hi:+.1f}]")


def print_differences(sms: dict, hits: dict, bootstrap: int):
    """Each later state model's difference from the first, per edge set, with its interval
    (hits: key -> {configuration: [correct, total]}; a key with no lateral point is skipped)."""
    if len(sms) < 2 or bootstrap <= 0:
        return
    first = next(iter(sms))
    for k in hits:
        if k.startswith(first + "_") or not any(k.startswith(m + "_") for m in sms) or not hits[k]:
            continue
        ref = first + k[k.index("_"):]
        d, lo, hi, n = paired_difference(hits[ref], hits[k], bootstrap)
        print(f"{k} - {ref}: {d:+.1f} points, 95 % interval over {n} resampled configurations "
              f"[{lo:+.1f}, {hi:+.1f}]")


if __name__ == "__main__":
    sys.exit(main())
