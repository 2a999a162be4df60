"""Forest benchmark: python benchmarks/forests.py [--quick] [--model PATH] [--out FILE]

Measured side by side in one run, on edge pixels (V_d) of a generated dataset (data/paper_train_s0,
else data/demo_train), the forest_edges problem (physical / non-physical):
  1. training time per tree at the paper's setting (5000 tests x 70 thresholds, 4 min samples,
     unlimited depth) on ~3000 class-balanced pixels: the project's forest, against
     scikit-learn's RandomForestClassifier and ExtraTreesClassifier (one tree each, n_jobs=2,
     max_features = all 5000 columns of a precomputed bank of the same pixel tests, entropy
     criterion, min_samples_leaf 4), with the held-out accuracy of small forests of each;
  2. inference time of a 60-tree forest_edges model on all V_d pixels of real frames (seed 000:
     < 40 ms per frame), split into channels + sample preparation and forest traversal;
  3. peak RAM (getrusage).
Timings are noisy on a shared machine: compare the numbers of one run, not across runs.
The full run writes its report to docs/bench_forests.txt.
"""
from __future__ import annotations

import argparse
import os
import platform
import resource
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from forests import Forest, pixeltests as pt  # noqa: E402

SEED000_TREE_MIN = 30  # seed 000 §VI: "training a tree for recognition takes about half an hour"
SEED000_FRAME_MS = 40  # seed 000 §VI: "inference of one frame takes less than 40 ms"


def _dataset():
    for d in ("data/paper_train_s0", "data/demo_train"):
        if (ROOT / d / "manifest.json").exists():
            return ROOT / d
    raise SystemExit("no dataset: run `python -m clothsim.generate data=paper workers=2` (or make demo) first")


def _model_cfg():
    from clothsim.configs import compose

    return compose("train", ["model=forest_edges"]).model


def _pixels(ds, configs, m, n, rng, balanced=True):
    from forests.training import edge_training_set

    X, img, fr, y = edge_training_set(ds, configs, m, progress=False)
    if balanced:
        idx = np.concatenate([rng.choice(np.flatnonzero(y == k), min(n // 2, (y == k).sum()), replace=False)
                              for k in (0, 1)])
    else:
        idx = rng.choice(len(y), min(n, len(y)), replace=False)
    idx = np.sort(idx)
    return X, img[idx], fr[idx], y[idx]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small run (fewer tests, samples, frames)")
    ap.add_argument("--model", default=str(ROOT / "outputs/runs/forest_edges/model.npz"),
                    help="trained forest_edges model for the inference timing (else a quick stand-in)")
    ap.add_argument("--out", default=None, help="report file (default docs/bench_forests.txt for a full run)")
    ap.add_argument("--threads", type=int, default=2)
    a = ap.parse_args(argv)
    import numba

    numba.set_num_threads(min(a.threads, numba.config.NUMBA_NUM_THREADS))
    from sklearn.ensemble import ExtraTreesClassifier, RandomForestClassifier

    from clothsim.dataset import Dataset
    from forests.towel import ForestEdges
    from forests.training import split_configurations

    lines = []

    def say(s=""):
        print(s, flush=True)
        lines.append(s)

    m = _model_cfg()
    tests, thresholds, min_samples = int(m.tests), int(m.thresholds), int(m.min_samples)
    n_train, n_test, n_trees = 3000, 3000, 5
    if a.quick:
        tests, n_train, n_test, n_trees = 500, 1000, 1000, 2
    root = _dataset()
    ds = Dataset(root)
    train, val = split_configurations(len(ds), float(m.val_fraction), 0)
    rng = np.random.default_rng(0)
    ntr_cfg = train[: (2 if a.quick else 8)]
    nva_cfg = val[: (1 if a.quick else 2)]
    say(f"# benchmarks/forests.py{' --quick' if a.quick else ''}  ({platform.node()}, {os.cpu_count()} CPUs, "
        f"numba {numba.__version__} {a.threads} threads; shared machine: compare within this run)")
    say(f"dataset {root.relative_to(ROOT)}: V_d pixels of {len(ntr_cfg)} training / {len(nva_cfg)} held-out "
        f"configurations (split by configuration)")
    t0 = time.perf_counter()
    Xtr, itr, ftr, ytr = _pixels(ds, ntr_cfg, m, n_train, rng)
    Xte, ite, fte, yte = _pixels(ds, nva_cfg, m, n_test, rng, balanced=False)
    say(f"samples: {len(ytr)} training (class-balanced), {len(yte)} held-out (natural mix, "
        f"{100 * yte.mean():.1f} % physical); prepared in {time.perf_counter() - t0:.1f} s")
    hp = dict(n_classes=2, tests=tests, thresholds=thresholds, min_samples=min_samples, max_depth=None, subset=1.0,
              test_mix=list(m.test_mix), mode="pixel", max_offset=float(m.max_offset),
              outside_depth=float(m.outside.depth), outside_curvature=float(m.outside.curvature))
    everything = lambda t, rng: np.arange(len(ytr))  # noqa: E731  (one tree = all training samples)
    Forest.fit(Xtr, itr[:40], ftr[:40], ytr[:40], trees=1, seed=0, **{**hp, "tests": 10})  # compile (cached)

    say()
    say(f"## 1. training one tree: {tests} tests x {thresholds} thresholds, min {min_samples} samples, no depth "
        f"limit, {len(ytr)} samples")
    t0 = time.perf_counter()
    ours = Forest.fit(Xtr, itr, ftr, ytr, trees=n_trees, seed=0, tree_samples=everything, **hp)
    t_ours = (time.perf_counter() - t0) / n_trees
    acc_f = (ours.predict_proba(Xte, ite, fte).argmax(1) == yte).mean()
    acc_1 = (ours.arrays["value"][ours.leaves(Xte, ite, fte)[:, 0]].argmax(1) == yte).mean()
    # the bank: the same kind of tests, drawn once, precomputed for scikit-learn
    kinds, pars = pt.random_tests(tests, seed=1, test_mix=list(m.test_mix), mode="pixel", max_offset=float(m.max_offset))
    out = np.array([float(m.outside.depth), float(m.outside.curvature)], np.float32)
    t0 = time.perf_counter()
    Btr = pt.evaluate_tests(Xtr, itr, ftr, kinds, pars, outside=out)
    Bte = pt.evaluate_tests(Xte, ite, fte, kinds, pars, outside=out)
    t_bank = time.perf_counter() - t0
    res = {}
    for name, cls in (("RandomForestClassifier", RandomForestClassifier), ("ExtraTreesClassifier", ExtraTreesClassifier)):
        clf = cls(n_estimators=n_trees, max_features=tests, criterion="entropy", min_samples_leaf=min_samples,
                  min_samples_split=2 * min_samples, bootstrap=False, n_jobs=2, random_state=0)
        t0 = time.perf_counter()
        clf.fit(Btr, ytr)
        res[name] = ((time.perf_counter() - t0) / n_trees, (clf.estimators_[0].predict(Bte) == yte).mean(),
                     (clf.predict(Bte) == yte).mean(), np.mean([e.tree_.max_depth for e in clf.estimators_]))
    st = ours.stats()
    say(f"{'method':<44}{'s / tree':>10}{'acc 1 tree':>12}{f'acc {n_trees} trees':>14}")
    say(f"{'forests (numba, fresh tests at every node)':<44}{t_ours:>10.2f}{acc_1:>12.3f}{acc_f:>14.3f}  "
        f"max depth {st['max_depth']}")
    for name, (t, a1, af, dep) in res.items():
        say(f"{'sklearn ' + name + ' on the bank':<44}{t:>10.2f}{a1:>12.3f}{af:>14.3f}  mean depth {dep:.0f}")
    say(f"(held-out accuracy of P(physical) > 0.5; bank of {tests} tests on {len(ytr) + len(yte)} samples: {t_bank:.2f} s, not counted above; sklearn "
        f"fits its {n_trees} trees in parallel with n_jobs=2, one core per tree)")
    rf = res["RandomForestClassifier"][0]
    et = res["ExtraTreesClassifier"][0]
    say(f"ratio sklearn / forests time per tree: RandomForest {rf / t_ours:.2f}x, ExtraTrees {et / t_ours:.2f}x")
    scale = 28800 / len(ytr)
    say(f"seed 000: ~{SEED000_TREE_MIN} min per recognition tree (28,800 images, i7); this forest: "
        f"{t_ours:.1f} s per tree on {len(ytr)} samples (~{t_ours * scale / 60:.1f} min if linear in samples at "
        f"28,800)")

    say()
    say("## 2. inference: forest_edges, all V_d pixels of a frame")
    path = Path(a.model)
    if path.exists():
        model = ForestEdges.load(path)
        src = str(path.relative_to(ROOT)) if path.is_relative_to(ROOT) else str(path)
    else:
        quick = Forest.fit(Xtr, itr, ftr, ytr, trees=60, seed=0, **{**hp, "tests": 20, "subset": 0.5})
        model = ForestEdges(quick, channels=dict(m.channels), ref_window=int(m.ref_window))
        src = f"a stand-in (no {path}): 60 trees of 20 tests"
    frames = []
    for i in nva_cfg:
        c = ds.configuration(i)
        for v in range(0, c["depth"].shape[0], max(1, c["depth"].shape[0] // (4 if a.quick else 10))):
            frames.append((c["depth"][v], c["labels"][v] > 0))
    model.probabilities(*frames[0])
    from forests.towel import edge_samples

    t_all, t_prep, npx = [], [], []
    for d, vd in frames:
        t0 = time.perf_counter()
        model.probabilities(d, vd)
        t_all.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        edge_samples(d, vd, **model._kw())
        t_prep.append(time.perf_counter() - t0)
        npx.append(int(vd.sum()))
    ms = 1000 * np.median(t_all)
    say(f"model: {src} ({model.forest.n_trees} trees, {model.forest.n_nodes} nodes, max depth "
        f"{model.forest.stats()['max_depth']})")
    say(f"{len(frames)} frames, median {int(np.median(npx))} V_d pixels: median {ms:.1f} ms per frame "
        f"(channels + samples {1000 * np.median(t_prep):.1f} ms, forest {ms - 1000 * np.median(t_prep):.1f} ms); "
        f"max {1000 * max(t_all):.1f} ms; seed 000: < {SEED000_FRAME_MS} ms -> "
        f"{'met' if ms < SEED000_FRAME_MS else 'NOT met'}")

    say()
    say(f"## 3. peak RAM (max RSS of this process): {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB")
    out_file = a.out or (None if a.quick else str(ROOT / "docs/bench_forests.txt"))
    if out_file:
        Path(out_file).write_text("\n".join(lines) + "\n")
        print(f"wrote {out_file}")


if __name__ == "__main__":
    main()
