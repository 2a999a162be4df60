"""Scoring edge classifiers on whole frames (seed 003 Table 3): the percentage of correctly
classified edge pixels, per-class precision / recall / F1, and accuracy against beta."""
from __future__ import annotations

import numpy as np
from tqdm import tqdm

from clothsim.dataset import Dataset, save_figure_atomic, write_text_atomic

from .frames import PHYSICAL, Frames
from .pipeline import fuse


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float, float]:
    """Rate k/n and its Wilson score interval (nan for n = 0)."""
    if n == 0:
        return float("nan"), float("nan"), float("nan")
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    # computed, a bound can land 1e-17 on the wrong side of the rate (at k = 0 or n), and a
    # negative error bar stops matplotlib: the interval always holds the rate
    return p, min(p, max(0.0, c - h)), max(p, min(1.0, c + h))


def counts(pred_physical: np.ndarray, truth: np.ndarray) -> dict:
    """truth: class ids (1 physical, 2 non-physical) at the same pixels."""
    t = truth == PHYSICAL
    p = np.asarray(pred_physical, bool)
    return {"tp": int((p & t).sum()), "fp": int((p & ~t).sum()), "fn": int((~p & t).sum()),
            "tn": int((~p & ~t).sum())}


def add(a: dict, b: dict) -> dict:
    return {k: a.get(k, 0) + b[k] for k in b}


def summary(c: dict) -> dict:
    n = c["tp"] + c["fp"] + c["fn"] + c["tn"]
    div = lambda a, b: float(a / b) if b else float("nan")
    out = {"pixels": n, "accuracy": div(c["tp"] + c["tn"], n)}
    for name, tp, fp, fn in (("physical", c["tp"], c["fp"], c["fn"]), ("nonphysical", c["tn"], c["fn"], c["fp"])):
        pr, rc = div(tp, tp + fp), div(tp, tp + fn)
        out[f"{name}_precision"], out[f"{name}_recall"] = pr, rc
        out[f"{name}_f1"] = div(2 * pr * rc, pr + rc) if pr == pr and rc == rc else float("nan")
    return out


def frame_probabilities(pipeline, frames: Frames, methods, progress=True, desc="frames", extra=None):
    """Per frame: (truth at V_d from labels_exact, truth from painted labels, {method: P}).
    extra: {name: f(depth, V_d) -> P(physical) in np.nonzero(V_d) order}, classifiers from
    outside edgenet (the forest baselines) scored on the same pixels."""
    out = []
    for i in tqdm(range(len(frames)), desc=desc, disable=not progress, leave=False):
        depth = frames.depth_mm[i].astype(np.float32) / 1000.0
        vd, p = pipeline.probabilities(depth, float(frames.z_ee[i]), methods)
        for name, f in (extra or {}).items():
            p[name] = np.asarray(f(depth, vd), np.float32)
        r, c = np.nonzero(vd)
        ex, lab = frames.exact[i][r, c], frames.labels[i][r, c]
        if ((ex == 0) | (lab == 0)).any():
            raise RuntimeError("V_d recomputed at inference differs from the dataset's: preprocessing "
                               "(gamma, Canny) must match the world's labels config")
        out.append((ex, lab, p))
    return out


def score_methods(per_frame, threshold: float, beta: float | None = None, truth: str = "exact") -> dict:
    res = {}
    for ex, lab, p in per_frame:
        t = ex if truth == "exact" else lab
        probs = dict(p)
        if beta is not None and "local" in p and "global" in p:
            probs["fused"] = fuse(p["local"], p["global"], beta)
        for m, pm in probs.items():
            res[m] = add(res.get(m, {}), counts(pm > threshold, t))
    return {m: summary(c) for m, c in res.items()}


def configuration_counts(per_frame, configs, threshold: float, beta: float | None = None,
                         truth: str = "exact") -> tuple[np.ndarray, dict]:
    """Edge pixels right and edge pixels in all, per configuration and method: (configuration ids,
    {method: (right, total)} as arrays in that order). Table 3's errors come in whole outline edges
    of a configuration, so the configuration, not the pixel, is the unit a resample draws."""
    configs = np.asarray(configs)
    if len(configs) != len(per_frame):
        raise ValueError(f"configs: expected one configuration id per frame ({len(per_frame)}), got {len(configs)}")
    ids = np.unique(configs)
    pos = {c: i for i, c in enumerate(ids.tolist())}
    out: dict = {}
    for (ex, lab, p), c in zip(per_frame, configs.tolist()):
        t = ex if truth == "exact" else lab
        probs = dict(p)
        if beta is not None and "local" in p and "global" in p:
            probs["fused"] = fuse(p["local"], p["global"], beta)
        for m, pm in probs.items():
            right, total = out.setdefault(m, (np.zeros(len(ids), np.int64), np.zeros(len(ids), np.int64)))
            right[pos[c]] += int(((pm > threshold) == (t == PHYSICAL)).sum())
            total[pos[c]] += len(t)
    return ids, out


def configuration_bootstrap(counts: dict, resamples: int, seed: int, level: float = 0.95,
                            pairs: tuple = ()) -> tuple[dict, dict]:
    """Percentile intervals of the pixel-weighted accuracy (a ratio of sums, as score_methods)
    over configurations drawn with replacement, the same draws for every method (so paired
    differences are fair). With few configurations a percentile interval is narrower than its level.
    counts: {method: (right, total)} per configuration (configuration_counts); pairs: (a, b)
    method names whose difference a - b also gets an interval.
    Returns ({method: (lo, hi)}, {(a, b): (lo, hi)})."""
    if resamples < 1:
        raise ValueError(f"resamples: expected a positive count, got {resamples}")
    if not 0 < level < 1:
        raise ValueError(f"level: expected a confidence level in (0, 1), got {level}")
    if not counts:
        return {}, {}
    n_cfg = {len(v[0]) for v in counts.values()}
    if len(n_cfg) != 1:
        raise ValueError(f"counts: every method needs the same configurations, got lengths {sorted(n_cfg)}")
    n = n_cfg.pop()
    idx = np.random.default_rng(seed).integers(0, n, size=(int(resamples), n))
    acc = {}
    for m, (right, total) in counts.items():
        tot = total[idx].sum(1)
        acc[m] = np.where(tot > 0, right[idx].sum(1) / np.maximum(tot, 1), np.nan)
    q = (100 * (1 - level) / 2, 100 * (1 + level) / 2)
    out = {m: tuple(float(v) for v in np.nanpercentile(a, q)) for m, a in acc.items()}
    diffs = {(a, b): tuple(float(v) for v in np.nanpercentile(acc[a] - acc[b], q))
             for a, b in pairs if a in acc and b in acc}
    return out, diffs


def accuracy_difference(ref: dict, other: dict, resamples: int, seed: int = 0):
    """(other - ref in accuracy points, 2.5 %, 97.5 %, units) from {unit: [right, total]} counts of
    two readings of the same units (configurations): the difference of the two pooled accuracies,
    with a percentile interval over units drawn with replacement, the same draws for both, so
    arms whose totals differ (several seeds' runs against one) compare."""
    keys = sorted(ref)
    if not keys or set(keys) != set(other):
        raise ValueError(f"accuracy_difference: both readings need the same units, got {len(ref)} and {len(other)}")
    a = np.array([ref[k] for k in keys], float)
    b = np.array([other[k] for k in keys], float)
    diff = lambda k: 100 * (b[k, 0].sum() / b[k, 1].sum() - a[k, 0].sum() / a[k, 1].sum())
    rng = np.random.default_rng(seed)
    boot = [diff(rng.integers(0, len(keys), len(keys))) for _ in range(int(resamples))]
    return diff(np.arange(len(keys))), *np.percentile(boot, [2.5, 97.5]), len(keys)


def beta_curve(per_frame, betas, threshold: float, truth: str = "labels") -> np.ndarray:
    acc = []
    for b in betas:
        c = {}
        for ex, lab, p in per_frame:
            c = add(c, counts(fuse(p["local"], p["global"], b) > threshold, lab if truth == "labels" else ex))
        acc.append(summary(c)["accuracy"])
    return np.asarray(acc)


# --- the recipe behind `python evaluate.py` (perception tables) -------------------------------

def dataset_seeds(root) -> set[int]:
    """Configuration seeds of a dataset, read from each file's metadata only."""
    import json
    from pathlib import Path

    seeds = set()
    for p in sorted(Path(root).glob("cfg_*.npz")):
        with np.load(p, allow_pickle=False) as z:
            seeds.add(int(json.loads(z["meta"].tobytes().decode())["seed"]))
    return seeds


def configuration_range(spec: str) -> tuple[str, list[int]]:
    """'DATASET' or 'DATASET:a:b' (configurations a..b-1) -> (root, configuration indices), the
    form the scripts take a part of a dataset in. It lives here, not in clothsim, because every
    clothsim module is part of the closed-loop attempts' cache fingerprint (unfolding.episodes)."""
    root, *cut = spec.split(":")
    if cut and (len(cut) != 2 or not all(x.isdigit() for x in cut)):
        raise ValueError(f"set {spec!r}: expected DATASET or DATASET:a:b (whole numbers a < b)")
    n = len(Dataset(root))
    if not cut:
        return root, list(range(n))
    a, b = (int(x) for x in cut)
    if not 0 <= a < b <= n:
        raise ValueError(f"set {spec!r}: configurations {a}:{b} outside 0:{n}")
    return root, list(range(a, b))


def ensure_test_dataset(cfg, cloth_key: str):
    from pathlib import Path

    from clothsim.generate import complete_dataset, generate
    from omegaconf import OmegaConf

    out = Path(str(cfg.test_dir).replace("{cloth}", cloth_key))
    c = OmegaConf.to_container(cfg, resolve=True)
    gcfg = {"world": c["world"], "camera": c["camera"], "data": c["data"], "cloth": c["cloths"][cloth_key],
            "seed": int(cfg.test_seed), "workers": int(cfg.generate.workers),
            "max_retries": int(cfg.generate.max_retries)}
    if complete_dataset(out, gcfg):
        return out
    generate(gcfg, out)
    return out


def _fmt(v):
    return "  -  " if v is None or v != v else f"{100 * v:5.1f}"


def edge_pipeline(cfg):
    """(OnnxPerception over the config's exported edge models models.local / global / own,
    the methods it has); a missing file is an error that names it."""
    from pathlib import Path

    from .runtime import OnnxPerception

    paths = {k: Path(v) for k in ("local", "global", "own") if (v := cfg.models.get(k))}
    missing = [f"models.{k}={p}" for k, p in paths.items() if not p.is_file()]
    if missing:
        raise FileNotFoundError("missing ONNX models (train them with train.py, or point models.<name> at "
                                "an export): " + ", ".join(missing))
    if not paths:
        raise ValueError("no edge model given: set models.local, models.global or models.own")
    pipe = OnnxPerception(local=paths.get("local"), global_=paths.get("global"), own=paths.get("own"),
                          beta=cfg.beta, threshold=cfg.threshold, threads=cfg.threads)
    return pipe, tuple(m for m in ("local", "global", "own") if m in pipe.available)


def script_pipeline(overrides):
    """(evaluate config composed with overrides, edge_pipeline(cfg)) for the diagnostic scripts; a
    missing or bad model file ends the script with the error's message instead of a traceback."""
    import sys

    from clothsim.configs import compose

    cfg = compose("evaluate", list(overrides))
    try:
        pipe, methods = edge_pipeline(cfg)
    except (FileNotFoundError, ValueError) as e:
        sys.exit(str(e))
    return cfg, pipe, methods


def validation_frames(cfg, pp):
    """The training towel's validation frames that choose beta: cfg.validation.frames evenly
    spaced frames of the validation configurations, split as train.py splits them."""
    from .frames import load_frames, split_by_configuration

    fr = load_frames(cfg.validation.dataset_dir, pp)
    _, val = split_by_configuration(fr, cfg.validation.val_fraction, cfg.validation.seed)
    del fr
    sel = np.linspace(0, len(val) - 1, min(int(cfg.validation.frames), len(val))).round().astype(int)
    return val.subset(np.unique(sel))


def run_perception(cfg, extra: dict | None = None) -> dict:
    """Table 3. extra: {name: f(depth, V_d) -> P} further classifiers for the table (see
    frame_probabilities); evaluate.py adds the forest baseline this way."""
    import json
    import logging
    from pathlib import Path

    from .frames import load_frames
    from .viz import edge_panel, save_png

    log = logging.getLogger("evaluate")
    # Table 3 reads the edge classifiers only (the corner-state and Hough models are for the
    # closed loop, which checks its own)
    paths = {k: Path(v) for k, v in cfg.models.items() if v and k in ("local", "global", "own", "forest_edges")}
    missing = [f"{k}: {p}" for k, p in paths.items() if not p.is_file()]
    if missing:
        raise FileNotFoundError("missing ONNX models (train them with train.py, or point models.<name> at "
                                "an export): " + ", ".join(missing))
    pipe, methods = edge_pipeline(cfg)
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    train_seeds = set()
    if Path(cfg.validation.dataset_dir).is_dir():
        train_seeds = dataset_seeds(cfg.validation.dataset_dir)
    else:
        log.warning("training dataset %s is not on disk: the test frames' seeds cannot be checked "
                    "against it (they differ by construction: test_seed vs the dataset's seed)",
                    cfg.validation.dataset_dir)

    # beta on the training towel's validation configurations only
    betas = list(cfg.validation.betas)
    beta_val, curve = None, None
    if {"local", "global"} <= set(methods) and Path(cfg.validation.dataset_dir).is_dir():
        val = validation_frames(cfg, pipe.pp)
        vpf = frame_probabilities(pipe, val, ("local", "global"), desc="validation frames")
        curve = beta_curve(vpf, betas, cfg.threshold, truth="labels")
        beta_val = float(betas[int(np.argmax(curve))])
        log.info("accuracy vs beta on %d validation frames: %s; best beta %.2f", len(val),
                 dict(zip(betas, np.round(curve, 4).tolist())), beta_val)
        _plot_beta(out / "accuracy_vs_beta.png", betas, curve, cfg.beta, beta_val)

    results, rows, per_cfg = {}, [], []
    boot = cfg.table3_bootstrap
    for key in cfg.cloths:
        root = ensure_test_dataset(cfg, key)
        seeds = dataset_seeds(root)
        overlap = seeds & train_seeds
        if overlap:
            raise RuntimeError(f"test frames of cloth {key} share configuration seeds with the training data: {sorted(overlap)}")
        fr = load_frames(root, pipe.pp, configurations=cfg.test_configurations)
        pf = frame_probabilities(pipe, fr, methods, desc=f"cloth {key}", extra=extra)
        res = score_methods(pf, cfg.threshold, beta=cfg.beta)
        if beta_val is not None:
            res["fused_beta_val"] = score_methods(pf, cfg.threshold, beta=beta_val)["fused"]
        res["_frames"] = len(fr)
        res["_painted_labels"] = score_methods(pf, cfg.threshold, beta=cfg.beta, truth="labels")
        ids, cc = configuration_counts(pf, fr.config, cfg.threshold, beta=cfg.beta)
        if beta_val is not None:
            cc["fused_beta_val"] = configuration_counts(pf, fr.config, cfg.threshold, beta=beta_val)[1]["fused"]
        res["_configurations"] = len(ids)
        ci, diffs = configuration_bootstrap(
            cc, int(boot.resamples), int(boot.seed), float(boot.level),
            pairs=tuple(("own", m) for m in ("fused", "local", *(extra or {})) if m != "own"))
        res["_config_intervals"] = ci
        res["_config_differences"] = {f"{a} - {b}": v for (a, b), v in diffs.items()}
        ds = Dataset(root)
        meta = {int(c): ds.meta(int(c)) for c in ids}
        for m, (right, total) in cc.items():
            per_cfg.extend({"cloth": key, "configuration": int(c), "seed": int(meta[int(c)]["seed"]),
                            "shape_change": meta[int(c)].get("shape_change"), "method": m, "pixels": int(t),
                            "accuracy": float(r / t) if t else float("nan")}
                           for c, r, t in zip(ids, right, total))
        results[key] = res
        for k in range(min(2, len(fr))):
            x = fr.x[k].astype(np.float32)
            vd = fr.exact[k] > 0
            r, c = np.nonzero(vd)
            for m in [m for m in ("own", "fused") if m in res]:
                p = np.full(vd.shape, np.nan, np.float32)
                p[r, c] = pf[k][2][m] if m in pf[k][2] else fuse(pf[k][2]["local"], pf[k][2]["global"], cfg.beta)
                save_png(out / f"edges_{key}_{k}_{m}.png", edge_panel(x, vd, p, fr.exact[k], pipe.pp, cfg.threshold))
    paper = cfg.paper_table3
    names = [m for m in ("local", "global", "fused", "fused_beta_val", "own", *(extra or {}))
             if any(m in r for r in results.values())]
    header = "cloth frames | " + " | ".join(f"{n:>14}" for n in names) + " | paper local | paper local+global"
    lines = ["% correctly classified edge pixels (labels_exact), "
             f"beta = {cfg.beta}" + (f", beta_val = {beta_val}" if beta_val is not None else ""), header]
    for key, res in results.items():
        lines.append(f"{key:>5} {res['_frames']:6d} | " + " | ".join(f"{_fmt(res[n]['accuracy']) if n in res else '  -  ':>14}" for n in names)
                     + f" | {paper.local.get(key)!s:>11} | {paper.fused.get(key)!s:>18}")
        for n in names:
            if n in res:
                s = res[n]
                lo, hi = res["_config_intervals"].get(n, (float("nan"), float("nan")))
                rows.append({"cloth": key, "method": n, "frames": res["_frames"], **s,
                             "configurations": res["_configurations"], "config_ci_lo": lo, "config_ci_hi": hi})
    lines.append("")
    lines.append("95 % Wilson intervals over edge pixels (pixels of one frame are not independent, so "
                 "these understate the frame-to-frame spread):")
    for key, res in results.items():
        iv = []
        for n in names:
            if n in res:
                k = int(round(res[n]["accuracy"] * res[n]["pixels"]))
                _, lo, hi = wilson(k, int(res[n]["pixels"]))
                iv.append(f"{n} [{100 * lo:.1f}, {100 * hi:.1f}]")
        lines.append(f"  {key}: " + ", ".join(iv))
    lines.append("")
    lines.append(f"{100 * float(boot.level):g} % intervals from a bootstrap over configurations ({int(boot.resamples)} "
                 f"resamples, seed {int(boot.seed)}; the same draws for every method, so the differences are paired; "
                 "with few configurations a percentile interval is narrower than its level):")
    for key, res in results.items():
        ci = res["_config_intervals"]
        iv = [f"{n} [{100 * ci[n][0]:.1f}, {100 * ci[n][1]:.1f}]" for n in names if n in ci]
        iv += [f"{n} [{100 * lo:+.1f}, {100 * hi:+.1f}]" for n, (lo, hi) in res["_config_differences"].items()]
        lines.append(f"  {key} ({res['_configurations']} configurations): " + ", ".join(iv))
    lines.append("")
    lines.append("per class (P / R / F1, %):")
    for r in rows:
        lines.append(f"  {r['cloth']} {r['method']:>14}: physical {_fmt(r['physical_precision'])}/{_fmt(r['physical_recall'])}/"
                     f"{_fmt(r['physical_f1'])}  non-physical {_fmt(r['nonphysical_precision'])}/"
                     f"{_fmt(r['nonphysical_recall'])}/{_fmt(r['nonphysical_f1'])}  ({r['pixels']} px)")
    text = "\n".join(lines)
    print(text)
    write_text_atomic(out / "table3.txt", text + "\n")
    import csv
    import io

    buf = io.StringIO(newline="")
    w = csv.DictWriter(buf, fieldnames=list(rows[0]))
    w.writeheader()
    w.writerows(rows)
    write_text_atomic(out / "table3.csv", buf.getvalue())
    if per_cfg:
        buf = io.StringIO(newline="")
        w = csv.DictWriter(buf, fieldnames=list(per_cfg[0]))
        w.writeheader()
        w.writerows(per_cfg)
        write_text_atomic(out / "table3_configurations.csv", buf.getvalue())
    summary_json = {"beta": cfg.beta, "beta_val": beta_val, "betas": betas,
                    "val_accuracy_vs_beta": None if curve is None else curve.tolist(), "results": results,
                    "models": {k: str(p) for k, p in paths.items()}}
    write_text_atomic(out / "table3.json", json.dumps(summary_json, indent=2))
    return summary_json


def _plot_beta(path, betas, curve, beta_paper, beta_val):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(4.5, 3.2), dpi=120)
    ax.plot(betas, 100 * np.asarray(curve), "o-")
    ax.axvline(beta_paper, color="grey", ls="--", label=f"paper beta = {beta_paper}")
    ax.axvline(beta_val, color="C1", ls=":", label=f"best on validation = {beta_val}")
    ax.set_xlabel("beta (Eq. 5)")
    ax.set_ylabel("edge pixel accuracy (%)")
    ax.set_title("fused accuracy vs beta (training towel, validation)", fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    save_figure_atomic(fig, path)
    plt.close(fig)
