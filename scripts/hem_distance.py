"""How far the cloth's border (its hem) lies from the edge pixels an edge model reads, seen or
hidden. The exact labels call a V_d pixel physical when a *visible* border point projects within
world.labels.exact_radius of it; a fold whose hem lies just behind it (a hem rolled back out of
sight, as a soft cloth's does) is non-physical although the border projects a few pixels away.
This counts the true non-physical V_d pixels by the image distance to the nearest projected border
point, visible or not, and the model's accuracy in each bin: are the folds an edge model reads as
hem far from any border, or rolled hems?

Each configuration is rebuilt from its seed (clothsim.generate.make_configuration with the
manifest's config) and its views are rendered again; the rebuilt exact labels must equal the
stored ones (else the dataset was made by other code, an error). The model reads the stored
frames, as Table 3 does. About 10-20 s per configuration of 8 views per worker on this CPU.
Scoring only: the mesh never steers.

    python scripts/hem_distance.py data/test30_b_s1000 --own models/own.onnx --configurations 30
"""
from __future__ import annotations

import argparse
import os
import sys
from multiprocessing import get_context

import numpy as np

import unfolding  # noqa: F401  (import before clothsim)
from clothsim.dataset import Dataset, write_text_atomic
from clothsim.generate import manifest_generate_config

BINS_PX = (3, 6, 10, 20)   # upper bin edges (px) after the first; the first is exact_radius


def border_distance(job) -> list[np.ndarray]:
    """Rebuild one configuration; per view, the image of each pixel's distance (px) to the nearest
    projected border point, visible or not; 0 within exact_radius as the labels measure it (their
    disk), so that the first bin holds exactly the pixels the labelling calls near the border."""
    import cv2

    from clothsim.camera import project
    from clothsim.generate import rebuilt_views
    from clothsim.labels import border_points, near

    cfg, index, seed, stored_exact = job
    out = []
    for v, world, f in rebuilt_views(cfg, seed):
        if not np.array_equal(f["labels_exact"], stored_exact[v]):
            raise RuntimeError(f"configuration {index} view {v}: the rebuilt exact labels differ from the stored "
                               "ones; the dataset was made by other code")
        sc = world.scene
        pts = border_points(sc.verts, sc.border, cfg["world"]["labels"]["exact_sample"])
        uv, z = project(pts, world.camera.K, f["pose"])     # float64, as the labels were made
        h, w = f["vd"].shape
        ui, vi = np.rint(uv[:, 0]).astype(int), np.rint(uv[:, 1]).astype(int)
        ok = (z > 0) & (ui >= 0) & (ui < w) & (vi >= 0) & (vi < h)
        free = np.ones((h, w), np.uint8)
        free[vi[ok], ui[ok]] = 0
        dist = cv2.distanceTransform(free, cv2.DIST_L2, cv2.DIST_MASK_PRECISE).astype(np.float32)
        dist[near(free == 0, int(cfg["world"]["labels"]["exact_radius"]))] = 0.0
        out.append(dist)
    return out


def _one_thread():
    os.environ.setdefault("OMP_NUM_THREADS", "1")


def bin_table(dist, truth_physical, right, first: float) -> tuple[str, list[dict]]:
    """Rows per distance bin of the true non-physical pixels: count, share, model accuracy."""
    from edgenet.evaluation import wilson

    edges = [first] + [b for b in BINS_PX if b > first]
    names = [f"<= {first:g} px"] + [f"{lo:g}-{hi:g} px" for lo, hi in zip(edges, edges[1:])] \
        + [f"> {edges[-1]:g} px"]
    idx = np.searchsorted(np.asarray(edges, float), dist, side="left")
    nonphys = ~truth_physical
    n_all, wrong_all = int(nonphys.sum()), int((nonphys & ~right).sum())
    rows, lines = [], [f"{'true non-physical pixels, distance to the nearest border point':<40} {'pixels':>8} {'share':>7} "
                       f"{'read right':>22} {'share of misread':>17}"]
    for k, name in enumerate(names):
        m = nonphys & (idx == k)
        n, ok = int(m.sum()), int((m & right).sum())
        p, lo, hi = wilson(ok, n)
        share_wrong = (n - ok) / wrong_all if wrong_all else float("nan")
        rows.append({"bin": name, "pixels": n, "right": ok, "share_of_misread": share_wrong})
        lines.append(f"{name:<40} {n:8d} {100 * n / max(n_all, 1):6.1f}% {100 * p:6.1f}% [{100 * lo:4.1f}, {100 * hi:5.1f}]"
                     f" {100 * share_wrong:16.1f}%")
    lines.append(f"{'all':<40} {n_all:8d} {100.0:6.1f}% {100 * (n_all - wrong_all) / max(n_all, 1):6.1f}%")
    return "\n".join(lines), rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("dataset")
    ap.add_argument("--own", default="models/own.onnx", help="edge model's ONNX export (the own model)")
    ap.add_argument("--configurations", type=int, default=None, help="only the first n configurations")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--threshold", type=float, default=0.5)
    ap.add_argument("--out", default=None, help="write the table here too")
    a = ap.parse_args(argv)
    if a.workers < 1:
        ap.error(f"--workers must be >= 1, got {a.workers}")
    if a.configurations is not None and a.configurations < 1:
        ap.error(f"--configurations must be >= 1, got {a.configurations}")
    from tqdm import tqdm

    from edgenet.frames import PHYSICAL
    from edgenet.runtime import OnnxPerception

    ds = Dataset(a.dataset)
    cfg = manifest_generate_config(ds.manifest["config"])
    n = len(ds) if a.configurations is None else min(len(ds), a.configurations)
    if n == 0:
        sys.exit(f"{a.dataset} holds no configuration files")
    confs = [ds.configuration(i) for i in range(n)]
    jobs = [(cfg, i, int(c["meta"]["seed"]), c["labels_exact"]) for i, c in enumerate(confs)]
    pool = get_context("spawn").Pool(a.workers, initializer=_one_thread) if a.workers > 1 and n > 1 else None
    try:
        dists = list(tqdm(pool.imap(border_distance, jobs) if pool else map(border_distance, jobs), total=n,
                          desc="configurations", file=sys.stderr))
    finally:
        if pool:
            pool.close()
    pipe = OnnxPerception(own=a.own, beta=1.0, threshold=a.threshold)
    D, T, R = [], [], []
    for c, dv in zip(confs, dists):
        for v in range(c["depth_mm"].shape[0]):
            vd, p = pipe.probabilities(c["depth_mm"][v].astype(np.float32) / 1000.0, float(c["z_ee"][v]), ["own"])
            r, cc = np.nonzero(vd)
            truth = c["labels_exact"][v][r, cc]
            if (truth == 0).any():    # (the stored V_d came from unquantised depth: a few pixels fewer is fine)
                raise RuntimeError("V_d recomputed at inference differs from the dataset's")
            D.append(dv[v][r, cc])
            T.append(truth == PHYSICAL)
            R.append((p["own"] > a.threshold) == (truth == PHYSICAL))
    D, T, R = np.concatenate(D), np.concatenate(T), np.concatenate(R)
    first = float(cfg["world"]["labels"]["exact_radius"])
    text, _ = bin_table(D, T, R, first)
    head = (f"{a.dataset}: {n} configurations, {len(D)} V_d pixels ({int(T.sum())} physical, {int((~T).sum())} "
            f"non-physical); model {a.own}: {100 * R.mean():.1f} % right (physical {100 * R[T].mean():.1f} %, "
            f"non-physical {100 * R[~T].mean():.1f} %)")
    print(head)
    print(text)
    if a.out:
        write_text_atomic(a.out, head + "\n" + text + "\n")


if __name__ == "__main__":
    main()
