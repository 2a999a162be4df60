"""A random forest of seed 000 pixel tests: training (tree by tree, tqdm), flat storage, inference.

All trees live in one set of flat arrays (node i of the forest: test kind, offsets, threshold,
children, class histogram; `roots[t]` is tree t's root), so inference is one numba loop over
samples x trees and saving is a handful of plain arrays (forests.io).

Samples are (feature images X (N, 2, H, W), image index (n,), frame (n, 4)): see pixeltests.
"""
from __future__ import annotations

import numpy as np
from numba import njit, prange

from . import pixeltests as pt
from .tree import CLASSIFY, grow_tree

# The hyperparameters a forest is trained with and saved with (io); values come from configs.
HYPER = ("n_classes", "trees", "tests", "thresholds", "min_samples", "max_depth", "subset", "test_mix",
         "mode", "max_offset", "outside_depth", "outside_curvature", "seed")


@pt.kernel
def _route_rows(X, img, frames, i0, i1, roots, kind, par, thr, left, right, outside, leaves):
    """leaves[i, t] = the leaf that sample i reaches in tree t (no reference counting: see kernel)."""
    for i in range(i0, i1):
        im = img[i]
        for t in range(roots.shape[0]):
            nd = roots[t]
            while kind[nd] >= 0:
                if pt.feature(X, im, frames, i, kind[nd], par, nd, outside) <= thr[nd]:
                    nd = left[nd]
                else:
                    nd = right[nd]
            leaves[i, t] = nd


@pt.kernel
def _average_rows(leaves, value, i0, i1, out):
    nt = leaves.shape[1]
    for i in range(i0, i1):
        for t in range(nt):
            for k in range(value.shape[1]):
                out[i, k] += value[leaves[i, t], k]
        for k in range(value.shape[1]):
            out[i, k] /= nt


_ROWS = 64  # samples per parallel work item at inference


@njit(parallel=True, cache=True)
def _leaves(X, img, frames, roots, kind, par, thr, left, right, outside):
    n = img.shape[0]
    leaves = np.empty((n, roots.shape[0]), np.int32)
    for b in prange((n + _ROWS - 1) // _ROWS):
        _route_rows(X, img, frames, b * _ROWS, min(n, b * _ROWS + _ROWS), roots, kind, par, thr, left, right,
                    outside, leaves)
    return leaves


@njit(parallel=True, cache=True)
def _predict(X, img, frames, roots, kind, par, thr, left, right, value, outside):
    n = img.shape[0]
    leaves = np.empty((n, roots.shape[0]), np.int32)
    out = np.zeros((n, value.shape[1]), np.float32)
    for b in prange((n + _ROWS - 1) // _ROWS):
        i0, i1 = b * _ROWS, min(n, b * _ROWS + _ROWS)
        _route_rows(X, img, frames, i0, i1, roots, kind, par, thr, left, right, outside, leaves)
        _average_rows(leaves, value, i0, i1, out)
    return out


def _positive_int(name, v, minimum=1):
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or int(v) < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {v!r}")
    return int(v)


def check_hyper(h: dict) -> dict:
    """Validate forest hyperparameters (clear errors naming the key), return a clean copy."""
    missing = [k for k in HYPER if k not in h]
    if missing:
        raise ValueError(f"forest hyperparameters missing: {missing}")
    out = dict(h)
    out["n_classes"] = _positive_int("n_classes", h["n_classes"], 2)
    for k in ("trees", "tests", "thresholds", "min_samples"):
        out[k] = _positive_int(k, h[k])
    if h["max_depth"] is not None:
        out["max_depth"] = _positive_int("max_depth", h["max_depth"], 0)
    s = float(h["subset"])
    if not 0 < s <= 1:
        raise ValueError(f"subset (fraction of samples per tree) must be in (0, 1], got {h['subset']!r}")
    out["subset"] = s
    pt.kind_cdf(h["test_mix"])
    out["test_mix"] = [float(x) for x in h["test_mix"]]
    pt.offset_range(h["mode"], h["max_offset"])
    out["max_offset"] = None if h["max_offset"] is None else float(h["max_offset"])
    out["outside_depth"] = float(h["outside_depth"])
    out["outside_curvature"] = float(h["outside_curvature"])
    out["seed"] = int(h["seed"])
    return out


def tree_seed(seed: int, t: int) -> int:
    """Tree t's seed: the same forest seed gives the same trees, and trees differ from each other."""
    return int(np.random.SeedSequence([int(seed), int(t)]).generate_state(2, np.uint32).view(np.uint64)[0])


class Forest:
    """Classification forest. `arrays` holds the flat trees; `hyper` the hyperparameters."""

    task = CLASSIFY
    ARRAYS = ("roots", "kind", "par", "thr", "left", "right", "depth", "counts", "value")

    def __init__(self, arrays: dict, hyper: dict):
        self.hyper = check_hyper(hyper)
        missing = [k for k in self.ARRAYS if k not in arrays]
        if missing:
            raise ValueError(f"{type(self).__name__} arrays missing: {missing}")
        self.arrays = {k: np.ascontiguousarray(v) for k, v in arrays.items()}
        self._outside = pt.outside_values(outside_depth=self.hyper["outside_depth"],
                                          outside_curvature=self.hyper["outside_curvature"])

    # --- training ---------------------------------------------------------------------------
    @classmethod
    def fit(cls, X, img, frames, y, *, n_classes: int, trees: int, tests: int, thresholds: int,
            min_samples: int, max_depth: int | None, subset: float, test_mix, mode: str,
            max_offset: float | None, outside_depth: float, outside_curvature: float, seed: int,
            tree_samples=None, progress: bool = False, desc: str = "trees", **task_kw) -> "Forest":
        """Train `trees` trees, each on its own random subset of the samples.

        y (n,) class labels in [0, n_classes). tree_samples(t, rng) -> sample indices for tree t
        replaces the default subset (a `subset` fraction drawn without replacement), e.g. a
        class-balanced pixel subsample per tree.
        """
        hyper = check_hyper(dict(n_classes=n_classes, trees=trees, tests=tests, thresholds=thresholds,
                                 min_samples=min_samples, max_depth=max_depth, subset=subset,
                                 test_mix=test_mix, mode=mode, max_offset=max_offset,
                                 outside_depth=outside_depth, outside_curvature=outside_curvature, seed=seed,
                                 **cls._task_hyper(task_kw)))
        X, img, frames = pt.check_samples(X, img, frames)
        y = np.ascontiguousarray(y).ravel()
        if y.shape != img.shape or y.dtype.kind not in "iub":
            raise ValueError(f"labels must be integers of shape {img.shape}, got {y.dtype} {y.shape}")
        y = y.astype(np.int64)
        if y.size and (y.min() < 0 or y.max() >= hyper["n_classes"]):
            raise ValueError(f"labels must lie in [0, {hyper['n_classes']}), got [{y.min()}, {y.max()}]")
        if y.size < 2 * hyper["min_samples"]:
            raise ValueError(f"need at least 2 * min_samples = {2 * hyper['min_samples']} samples, got {y.size}")
        extra = cls._task_inputs(task_kw, y)
        cdf = pt.kind_cdf(hyper["test_mix"])
        lo, hi = pt.offset_range(hyper["mode"], hyper["max_offset"])
        outside = pt.outside_values(outside_depth=hyper["outside_depth"],
                                    outside_curvature=hyper["outside_curvature"])
        from tqdm import tqdm

        grown = []
        for t in tqdm(range(hyper["trees"]), desc=desc, disable=not progress, unit="tree"):
            ts = tree_seed(hyper["seed"], t)
            rng = np.random.default_rng(ts)
            if tree_samples is None:
                k = max(2 * hyper["min_samples"], int(round(hyper["subset"] * y.size)))
                idx = np.sort(rng.choice(y.size, size=min(k, y.size), replace=False))
            else:
                idx = np.asarray(tree_samples(t, rng), np.int64)
                if idx.ndim != 1 or idx.size < 2 * hyper["min_samples"] or idx.min() < 0 or idx.max() >= y.size:
                    raise ValueError(f"tree_samples({t}) must return >= {2 * hyper['min_samples']} sample "
                                     f"indices in [0, {y.size})")
            grown.append(grow_tree(X, img, frames, y, idx, n_classes=hyper["n_classes"], tests=hyper["tests"],
                                   thresholds=hyper["thresholds"], min_samples=hyper["min_samples"],
                                   max_depth=hyper["max_depth"], kind_cdf=cdf, offset_lo=lo, offset_hi=hi,
                                   outside=outside, seed=ts, task=cls.task, **extra))
        return cls(cls._concat(grown), hyper)

    @classmethod
    def _task_hyper(cls, kw):
        if kw:
            raise TypeError(f"unexpected arguments for a classification forest: {sorted(kw)}")
        return {}

    @classmethod
    def _task_inputs(cls, kw, y):
        return {}

    @staticmethod
    def _concat(grown: list) -> dict:
        sizes = np.array([len(g["kind"]) for g in grown])
        base = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int32)
        out = {"roots": base.copy()}
        for k in ("kind", "par", "thr", "depth", "counts", "objective"):
            out[k] = np.concatenate([g[k] for g in grown])
        for k in ("left", "right"):
            out[k] = np.concatenate([np.where(g[k] >= 0, g[k] + b, -1) for g, b in zip(grown, base)]).astype(np.int32)
        cnt = out["counts"].astype(np.float32)
        out["value"] = cnt / np.maximum(cnt.sum(1, keepdims=True), 1)
        vbase = np.concatenate([[0], np.cumsum([len(g["votes"]) for g in grown])[:-1]]).astype(np.int64)
        out["vote_start"] = np.concatenate([g["vote_start"] + b for g, b in zip(grown, vbase)])
        out["vote_count"] = np.concatenate([g["vote_count"] for g in grown])
        out["votes"] = np.concatenate([g["votes"] for g in grown]).astype(np.float32).reshape(-1, 2)
        return out

    # --- inference --------------------------------------------------------------------------
    def _route_args(self):
        a = self.arrays
        return a["roots"], a["kind"], a["par"], a["thr"], a["left"], a["right"]

    def predict_proba(self, X, img, frames) -> np.ndarray:
        """Average leaf class distribution over the trees, (n, n_classes) float32."""
        X, img, frames = pt.check_samples(X, img, frames)
        if img.size == 0:
            return np.zeros((0, self.hyper["n_classes"]), np.float32)
        return _predict(X, img, frames, *self._route_args(), self.arrays["value"], self._outside)

    def leaves(self, X, img, frames) -> np.ndarray:
        """Leaf node index reached in every tree, (n, trees) int32."""
        X, img, frames = pt.check_samples(X, img, frames)
        return _leaves(X, img, frames, *self._route_args(), self._outside)

    # --- facts ------------------------------------------------------------------------------
    @property
    def n_trees(self) -> int:
        return len(self.arrays["roots"])

    @property
    def n_nodes(self) -> int:
        return len(self.arrays["kind"])

    def stats(self) -> dict:
        a = self.arrays
        leaf = a["kind"] < 0
        return {"trees": self.n_trees, "nodes": self.n_nodes, "leaves": int(leaf.sum()),
                "max_depth": int(a["depth"].max()), "mean_leaf_depth": float(a["depth"][leaf].mean())}

    def save(self, path, meta: dict | None = None) -> None:
        from .io import save_model

        save_model(path, self, meta=meta)
