"""Dataset-generation speed on this machine, measured side by side in one run.

    python benchmarks/generation.py            # full: includes 1600 frames at V = 40, 2 workers
    python benchmarks/generation.py --quick    # a few configurations only

Prints: seconds per settled configuration and per frame (one process), the speed-up of 2 workers
over 1 on the same configurations, the wall time of the paper-scale dataset (data=paper:
40 configurations x 40 views = 1600 frames) with 2 workers, and peak RAM per process.
"""
from __future__ import annotations

import argparse
import os
import resource
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np


def _cfg(*over):
    from omegaconf import OmegaConf

    from clothsim.configs import compose
    return OmegaConf.to_container(compose("generate", list(over)), resolve=True)


def per_item(n_cfg: int, views: int) -> tuple[float, float]:
    from clothsim.generate import config_seed, make_configuration

    cfg = _cfg()
    t_cfg, t_frame = [], []
    for i in range(n_cfg):
        t = time.perf_counter()
        world, rec, rng = make_configuration(cfg, config_seed(99, i, 0))
        t_cfg.append(time.perf_counter() - t)
        try:
            for k in range(views):
                t = time.perf_counter()
                world.render(world.view_pose(360.0 * k / views), rng)
                t_frame.append(time.perf_counter() - t)
        finally:
            world.close()
    return float(np.mean(t_cfg)), float(np.mean(t_frame))


def timed_generate(out: Path, *over) -> float:
    from clothsim.generate import generate

    t = time.perf_counter()
    generate(_cfg(*over), out, progress=True)
    return time.perf_counter() - t


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--keep", default="data/bench_paper", help="where the 1600-frame dataset is kept")
    ap.add_argument("--scale-configs", type=int, default=6, help="configurations for the 1-vs-2 worker comparison")
    a = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="clothsim_bench_"))
    rows = []
    try:
        n = 2 if a.quick else 3
        s_cfg, s_frame = per_item(n, 8)
        rows.append(("seconds per settled configuration (1 process)", f"{s_cfg:.2f} s"))
        rows.append(("seconds per frame: render + noise + labels + ground truth", f"{s_frame * 1000:.0f} ms"))
        nc = 2 if a.quick else a.scale_configs
        over = [f"data.configurations={nc}", "data.views=40", "seed=7"]
        t1 = timed_generate(tmp / "w1", *over, "workers=1")
        t2 = timed_generate(tmp / "w2", *over, "workers=2")
        rows.append((f"{nc} configurations x 40 views, 1 worker", f"{t1:.1f} s"))
        rows.append((f"{nc} configurations x 40 views, 2 workers", f"{t2:.1f} s"))
        rows.append(("speed-up of 2 workers over 1 (target >= 1.7x)", f"{t1 / t2:.2f}x"))
        if not a.quick:
            paper = Path(a.keep)
            shutil.rmtree(paper, ignore_errors=True)
            tp = timed_generate(paper, "data=paper", "workers=2")
            rows.append(("1600 frames at V = 40 (data=paper), 2 workers (target <= 600 s)", f"{tp:.0f} s"))
            size = sum(p.stat().st_size for p in paper.glob("*.npz"))
            rows.append(("dataset size on disk, 1600 frames", f"{size / 2**20:.0f} MiB"))
        rss_self = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        rss_child = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
        rows.append(("peak RAM, main process (ran the 1-worker jobs)", f"{rss_self:.0f} MiB"))
        rows.append(("peak RAM, largest worker process", f"{rss_child:.0f} MiB"))
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    print(f"\nclothsim dataset generation, {os.cpu_count()} CPU cores")
    w = max(len(r[0]) for r in rows)
    for k, v in rows:
        print(f"  {k:<{w}}  {v}")


if __name__ == "__main__":
    main()
