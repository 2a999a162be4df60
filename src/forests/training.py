"""The forest recipe behind train.py (model=forest_edges | hough_corner).

Makes the dataset if it is missing (clothsim's public generator, as edgenet's recipe does),
splits it by configuration (never by view: the views of one configuration are near-duplicates;
the same split as the CNNs for the same seed and val_fraction), prepares samples, trains with a
progress bar over trees, scores the held-out configurations through the models' public
inference path, writes <output_dir>/model.npz (atomically), config.yaml and metrics.json, and
returns the validation metric named by cfg.optimized_metric (for Hydra sweeps).
"""
from __future__ import annotations

import logging
import math
import time
from pathlib import Path

import numpy as np
from omegaconf import DictConfig, OmegaConf

from clothsim.dataset import Dataset, write_json_atomic, write_text_atomic
from clothsim.generate import ensure_dataset

from . import pixeltests as pt
from .forest import Forest
from .hough import HoughForest
from .towel import ForestEdges, HoughCorner, corner_sample, edge_samples, lateral_corners

log = logging.getLogger(__name__)
# validation scores a forest's binary probability by its argmax (as edgenet.lit.ARGMAX): a
# decision rule, not a tuned threshold
ARGMAX = 0.5
KINDS = ("forest_edges", "hough_corner")
PHYSICAL, NONPHYSICAL = 1, 2


def split_configurations(n: int, val_fraction: float, seed: int) -> tuple[list[int], list[int]]:
    """Train / validation configuration indices; the rule of edgenet.frames.split_by_configuration."""
    if n < 2:
        raise ValueError(f"need at least 2 configurations to split train/val, got {n}")
    if not 0 < float(val_fraction) < 1:
        raise ValueError(f"val_fraction must be in (0, 1), got {val_fraction}")
    rng = np.random.default_rng(seed)
    cfgs = np.arange(n)
    n_val = min(n - 1, max(1, int(round(val_fraction * n))))
    val = set(rng.choice(cfgs, n_val, replace=False).tolist())
    return [i for i in range(n) if i not in val], sorted(val)


def _frames(ds: Dataset, configs, max_views):
    """Yield (configuration index, view, configuration dict) for the chosen configurations."""
    for i in configs:
        c = ds.configuration(i)
        V = c["depth"].shape[0] if max_views is None else min(int(max_views), c["depth"].shape[0])
        for v in range(V):
            yield i, v, c


def _forest_kw(m) -> dict:
    return dict(trees=int(m.trees), tests=int(m.tests), thresholds=int(m.thresholds),
                min_samples=int(m.min_samples), max_depth=None if m.max_depth is None else int(m.max_depth),
                subset=float(m.subset), test_mix=list(m.test_mix), max_offset=m.get("max_offset"),
                outside_depth=float(m.outside.depth), outside_curvature=float(m.outside.curvature),
                seed=int(m.seed))


def _stack(Xs: list, outside: np.ndarray) -> np.ndarray:
    """Stack (2, h, w) feature crops into (N, 2, Hmax, Wmax), padding with the outside constants:
    what a probe outside a frame reads, so padding changes no response."""
    Hm = max(x.shape[1] for x in Xs)
    Wm = max(x.shape[2] for x in Xs)
    out = np.empty((len(Xs), 2, Hm, Wm), np.float32)
    out[:, 0] = outside[0]
    out[:, 1] = outside[1]
    for i, x in enumerate(Xs):
        out[i, :, :x.shape[1], :x.shape[2]] = x
    return out


# --- forest_edges ---------------------------------------------------------------------------


def _edge_kw(m) -> dict:
    return dict(channels=OmegaConf.to_container(m.channels, resolve=True), ref_window=int(m.ref_window),
                max_offset=float(m.max_offset), outside_depth=float(m.outside.depth),
                outside_curvature=float(m.outside.curvature))


def edge_training_set(ds: Dataset, configs, m, progress: bool = True):
    """Feature crops of every training frame and all their V_d pixels (painted labels)."""
    from tqdm import tqdm

    kw = _edge_kw(m)
    Xs, img, frames, y = [], [], [], []
    it = _frames(ds, configs, m.get("max_views"))
    for _, v, c in tqdm(it, desc="edge samples", disable=not progress, leave=False, unit="frame"):
        lab = c["labels"][v]
        vd = lab > 0
        X, fr, (r, cc) = edge_samples(c["depth"][v], vd, **kw)
        if len(fr) == 0:
            continue
        Xs.append(X[0])
        img.append(np.full(len(fr), len(Xs) - 1, np.int32))
        frames.append(fr)
        y.append((lab[r, cc] == PHYSICAL).astype(np.int64))
    if not Xs:
        raise ValueError("no edge pixels (V_d) in the training frames")
    outside = pt.outside_values(outside_depth=kw["outside_depth"], outside_curvature=kw["outside_curvature"])
    return _stack(Xs, outside), np.concatenate(img), np.concatenate(frames), np.concatenate(y)


def balanced_sampler(img: np.ndarray, y: np.ndarray, n_images: int, *, subset: float, pixels_per_tree: int):
    """tree_samples for Forest.fit: a random `subset` of the frames, then pixels_per_tree pixels
    of them, half physical and half non-physical (fewer when a class runs short)."""
    by_class = [np.flatnonzero(y == k) for k in (0, 1)]

    def draw(t, rng):
        keep = np.zeros(n_images, bool)
        keep[rng.choice(n_images, max(1, int(round(subset * n_images))), replace=False)] = True
        out = []
        for idx in by_class:
            pool = idx[keep[img[idx]]]
            k = min(len(pool), pixels_per_tree // 2)
            out.append(rng.choice(pool, k, replace=False))
        return np.sort(np.concatenate(out))
    return draw


def score_edges(model: ForestEdges, ds: Dataset, configs, max_views, progress: bool = True) -> dict:
    """Validation accuracy of P(physical) > 0.5 on all V_d pixels of held-out frames, against the
    painted labels (what the forest learnt; the CNNs' val/acc) and the exact mesh labels."""
    from tqdm import tqdm

    tp = {"labels": np.zeros((2, 2), np.int64), "labels_exact": np.zeros((2, 2), np.int64)}
    t_inf, n_frames = 0.0, 0
    for _, v, c in tqdm(_frames(ds, configs, max_views), desc="validation", disable=not progress, leave=False):
        vd = c["labels"][v] > 0
        t0 = time.perf_counter()
        p = model.probabilities(c["depth"][v], vd)
        t_inf += time.perf_counter() - t0
        n_frames += 1
        pred = (p > ARGMAX).astype(int)
        for key in tp:
            truth = (c[key][v][vd] == PHYSICAL).astype(int)
            np.add.at(tp[key], (truth, pred), 1)
    out = {}
    for key, cm in tp.items():
        name = "val/acc" if key == "labels" else "val/acc_exact"
        n = cm.sum()
        out[name] = float(np.trace(cm) / n) if n else float("nan")
        rec = cm.diagonal() / np.maximum(cm.sum(1), 1)
        out[name.replace("acc", "balanced_acc")] = float(rec.mean())
        out[name.replace("acc", "physical_recall")] = float(rec[1])
    out["val/pixels"] = int(tp["labels"].sum())
    out["val/frames"] = n_frames
    out["val/ms_per_frame"] = 1000 * t_inf / max(n_frames, 1)
    return out


def train_forest_edges(ds: Dataset, train, val, m, progress: bool = True):
    t0 = time.perf_counter()
    X, img, frames, y = edge_training_set(ds, train, m, progress)
    log.info("forest_edges: %d training frames, %d V_d pixels (%.1f %% physical), features %s (%.0f MB)",
             X.shape[0], len(y), 100 * y.mean(), X.shape, X.nbytes / 2**20)
    t_prep = time.perf_counter() - t0
    sampler = balanced_sampler(img, y, X.shape[0], subset=float(m.subset), pixels_per_tree=int(m.pixels_per_tree))
    t1 = time.perf_counter()
    forest = Forest.fit(X, img, frames, y, n_classes=2, mode="pixel", tree_samples=sampler, progress=progress,
                        desc="forest_edges trees", **_forest_kw(m))
    t_fit = time.perf_counter() - t1
    del X
    ek = _edge_kw(m)
    model = ForestEdges(forest, channels=ek["channels"], ref_window=ek["ref_window"])
    metrics = score_edges(model, ds, val, m.get("max_views"), progress)
    metrics.update({"train/frames": int(img.max()) + 1, "train/pixels_pool": int(len(y)),
                    "time/prepare_s": t_prep, "time/fit_s": t_fit, "time/s_per_tree": t_fit / forest.n_trees,
                    **{f"forest/{k}": v for k, v in forest.stats().items()}})
    return model, metrics


# --- hough_corner ---------------------------------------------------------------------------


def _corner_kw(m) -> dict:
    return dict(gamma=float(m.gamma), channels=OmegaConf.to_container(m.channels, resolve=True),
                canonical=None if m.canonical is None else int(m.canonical),
                outside_depth=float(m.outside.depth), outside_curvature=float(m.outside.curvature))


def corner_targets(c: dict, v: int):
    """Per side: (visible, (row, col)) of the lateral real corner in view v, or None."""
    lc = lateral_corners(c["corner_pixels"][v], int(c["held_corner"]), c["left_pixel"][v], c["right_pixel"][v])
    if lc is None:
        return None
    out = {}
    for side, k in zip(("left", "right"), lc):
        x, yy = c["corner_pixels"][v][k]
        out[side] = (bool(c["corner_visible"][v][k]), (float(yy), float(x)))
    return out


def corner_training_set(ds: Dataset, configs, m, progress: bool = True):
    """Two samples per frame: the left side as seen, the right side as the left side of the
    mirrored frame; targets are visibility and position normalised to the cloth's bbox."""
    from tqdm import tqdm

    kw = _corner_kw(m)
    Xs, vis, pos, skipped = [], [], [], 0
    for _, v, c in tqdm(_frames(ds, configs, m.get("max_views")), desc="corner samples", disable=not progress,
                        leave=False, unit="frame"):
        tg = corner_targets(c, v)
        if tg is None:
            skipped += 1
            continue
        depth = c["depth"][v]
        W = depth.shape[1]
        for side in ("left", "right"):
            seen, (r, col) = tg[side]
            d = depth if side == "left" else np.ascontiguousarray(depth[:, ::-1])
            if side == "right":
                col = W - 1 - col
            X, box = corner_sample(d, float(c["z_ee"][v]), **kw)
            if X is None:
                skipped += 1
                continue
            Xs.append(X)
            vis.append(int(seen))
            pos.append(((r - box[0]) / box[2], (col - box[1]) / box[3]) if seen else (0.0, 0.0))
    if not Xs:
        raise ValueError("no usable training frames for hough_corner (held point never a corner?)")
    outside = pt.outside_values(outside_depth=kw["outside_depth"], outside_curvature=kw["outside_curvature"])
    X = _stack(Xs, outside)
    frames = pt.bbox_frames([[0, 0, x.shape[1], x.shape[2]] for x in Xs])
    return X, frames, np.array(vis, np.int64), np.array(pos, np.float32), skipped


def score_corners(model: HoughCorner, ds: Dataset, configs, max_views, *, hit_radius: float,
                  progress: bool = True) -> dict:
    """Held-out visibility accuracy (P > 0.5), and for visible corners the pixel error of the
    point and the fraction within hit_radius pixels."""
    from tqdm import tqdm

    ok, n, errs, t_inf, pv = 0, 0, [], 0.0, []
    for _, v, c in tqdm(_frames(ds, configs, max_views), desc="validation", disable=not progress, leave=False):
        tg = corner_targets(c, v)
        if tg is None:
            continue
        for side in ("left", "right"):
            seen, (r, col) = tg[side]
            t0 = time.perf_counter()
            p, (pr, pc), _ = model.predict(c["depth"][v], float(c["z_ee"][v]), side)
            t_inf += time.perf_counter() - t0
            ok += int((p > ARGMAX) == seen)
            n += 1
            pv.append(seen)
            if seen:
                errs.append(math.hypot(pr - r, pc - col) if pr == pr else float("inf"))
    errs = np.array(errs) if errs else np.zeros(0)
    return {"val/acc": ok / n if n else float("nan"), "val/samples": n,
            "val/visible_fraction": float(np.mean(pv)) if pv else float("nan"),
            "val/median_px_error": float(np.median(errs)) if errs.size else float("nan"),
            "val/hit_rate": float((errs <= hit_radius).mean()) if errs.size else float("nan"),
            "val/ms_per_prediction": 1000 * t_inf / max(n, 1)}


def train_hough_corner(ds: Dataset, train, val, m, progress: bool = True):
    t0 = time.perf_counter()
    X, frames, vis, pos, skipped = corner_training_set(ds, train, m, progress)
    log.info("hough_corner: %d samples (%.1f %% visible; %d skipped), features %s (%.0f MB)", len(vis),
             100 * vis.mean(), skipped, X.shape, X.nbytes / 2**20)
    t_prep = time.perf_counter() - t0
    t1 = time.perf_counter()
    forest = HoughForest.fit(X, np.arange(len(vis)), frames, vis, positions=pos, spread=str(m.spread),
                             regression_p=float(m.regression_p), mode="bbox", progress=progress,
                             desc="hough_corner trees", **_forest_kw(m))
    t_fit = time.perf_counter() - t1
    del X
    ck = _corner_kw(m)
    model = HoughCorner(forest, channels=ck["channels"], gamma=ck["gamma"], canonical=ck["canonical"],
                        sigma=float(m.sigma))
    metrics = score_corners(model, ds, val, m.get("max_views"), hit_radius=float(m.hit_radius), progress=progress)
    metrics.update({"train/samples": int(len(vis)), "train/visible_fraction": float(vis.mean()),
                    "time/prepare_s": t_prep, "time/fit_s": t_fit, "time/s_per_tree": t_fit / forest.n_trees,
                    **{f"forest/{k}": v for k, v in forest.stats().items()}})
    return model, metrics


# --- the recipe -----------------------------------------------------------------------------


def run(cfg: DictConfig) -> float | None:
    m = cfg.model
    kind = m.get("kind")
    if kind not in KINDS:
        raise ValueError(f"model.kind must be one of {KINDS} for a forests model, got {kind!r}")
    if cfg.get("threads"):
        import numba

        numba.set_num_threads(min(int(cfg.threads), numba.config.NUMBA_NUM_THREADS))
    out = Path(cfg.paths.output_dir)
    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out / "config.yaml", OmegaConf.to_yaml(cfg, resolve=True))
    ds = Dataset(ensure_dataset(cfg))
    n = len(ds) if m.get("max_configurations") is None else min(len(ds), int(m.max_configurations))
    train, val = split_configurations(n, float(m.val_fraction), int(cfg.seed))
    log.info("%s: %d training / %d validation configurations of %s", kind, len(train), len(val), ds.root)
    progress = bool(m.get("progress", True))
    t0 = time.perf_counter()
    fn = train_forest_edges if kind == "forest_edges" else train_hough_corner
    model, metrics = fn(ds, train, val, m, progress)
    metrics["time/total_s"] = time.perf_counter() - t0
    model.info = {"dataset": str(ds.root), "train_configurations": train, "val_configurations": val,
                  "metrics": metrics}
    model.save(out / "model.npz")
    write_json_atomic(out / "metrics.json", metrics)
    log.info("%s: %s -> %s", kind, {k: round(v, 4) if isinstance(v, float) else v for k, v in metrics.items()},
             out / "model.npz")
    key = cfg.get("optimized_metric", "val/acc")
    val_metric = metrics.get(key, metrics.get("val/acc"))
    return None if val_metric is None else float(val_metric)
